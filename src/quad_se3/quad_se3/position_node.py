"""``position`` node of quad_se3: the SE(3) geometric position loop (quad_se3.geometric) in
the position loop's role, on the study's topics (quad_core.loop_nodes.PositionLoopNode):

    ros2 run quad_se3 position          # node /se3_position
    ./quad fly --position se3

Gains per axis (kx_*, kv_*: accelerations per m and per m/s of error, 1/s^2 and 1/s) and
the limits are declared parameters; a set that the law refuses is refused with the reason.
"""
from __future__ import annotations

from quad_core.loop_nodes import loop_factory, loop_main
from quad_se3.loops import POSITION

make_node = loop_factory(POSITION)   # what a container builds
main = loop_main(POSITION)


if __name__ == "__main__":
    main()

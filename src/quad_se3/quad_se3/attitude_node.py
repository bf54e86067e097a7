"""``attitude`` node of quad_se3: the SE(3) geometric attitude loop on SO(3)
(quad_se3.geometric) in the attitude loop's role, on the study's topics
(quad_core.loop_nodes.AttitudeLoopNode):

    ros2 run quad_se3 attitude          # node /se3_attitude
    ./quad fly --attitude se3

Gains per body axis (kr_*: N m/rad, kw_*: N m s/rad), the model inertia and the torque
bounds are declared parameters. ``~/reset`` forgets the previous setpoint (the source of
the rate feed-forward).
"""
from __future__ import annotations

from quad_core.loop_nodes import loop_factory, loop_main
from quad_se3.loops import ATTITUDE

make_node = loop_factory(ATTITUDE)   # what a container builds
main = loop_main(ATTITUDE)


if __name__ == "__main__":
    main()

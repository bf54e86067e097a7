"""``position`` node of quad_pid: the cascaded PID position loop (quad_pid.pid, PX4 style)
in the position loop's role, on the study's topics (quad_core.loop_nodes.PositionLoopNode):

    ros2 run quad_pid position          # node /pid_position
    ./quad fly --position pid

Gains (position P, velocity PID, horizontal and vertical apart), the velocity and tilt
limits and the integrator bound are declared parameters; ``~/reset`` clears the integrator.
"""
from __future__ import annotations

from quad_core.loop_nodes import loop_factory, loop_main
from quad_pid.loops import POSITION

make_node = loop_factory(POSITION)   # what a container builds
main = loop_main(POSITION)


if __name__ == "__main__":
    main()

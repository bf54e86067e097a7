"""``attitude`` node of quad_pid: the cascaded PID attitude loop (quad_pid.pid, attitude P
-> rate PID, PX4 style) in the attitude loop's role, on the study's topics
(quad_core.loop_nodes.AttitudeLoopNode):

    ros2 run quad_pid attitude          # node /pid_attitude
    ./quad fly --attitude pid

Gains per body axis, the rate and torque limits, the integrator bound and the model
inertia are declared parameters; ``~/reset`` clears the integrator and the rate memory.
"""
from __future__ import annotations

from quad_core.loop_nodes import loop_factory, loop_main
from quad_pid.loops import ATTITUDE

make_node = loop_factory(ATTITUDE)   # what a container builds
main = loop_main(ATTITUDE)


if __name__ == "__main__":
    main()

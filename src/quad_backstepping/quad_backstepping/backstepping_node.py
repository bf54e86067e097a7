"""``controller`` node of quad_backstepping: the position loop of Figure 2.

Inputs: ``state`` (nav_msgs/Odometry) and ``reference`` (MultiDOFJointTrajectory), paired
by identical stamps. Outputs, with the same stamp: ``attitude_setpoint``
(geometry_msgs/QuaternionStamped: phi_d, theta_d, psi_d) and ``thrust``
(geometry_msgs/WrenchStamped, force.z = U1). Gains k1..k6 and the limits are parameters
(quad_backstepping.loops.BacksteppingParams: ``ros2 param set /backstepping k1 20.0``); a
gain <= 0 is refused with the reason. ``disturbance_observer:=true`` makes the law
offset-free (docs/offset_free.md); ``~/reset`` clears the observer's estimate.
The node itself is quad_core.loop_nodes.PositionLoopNode, as for every position loop.
"""
from __future__ import annotations

from quad_backstepping.loops import BACKSTEPPING
from quad_core.loop_nodes import loop_factory, loop_main

make_node = loop_factory(BACKSTEPPING)   # what a container builds
main = loop_main(BACKSTEPPING)


if __name__ == "__main__":
    main()

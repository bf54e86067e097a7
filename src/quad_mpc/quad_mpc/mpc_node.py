"""``controller`` node of quad_mpc: the attitude loop of Figure 2 (LPV-MPC on OSQP).

Inputs, paired by identical stamps: ``state`` (nav_msgs/Odometry), ``attitude_setpoint``
(geometry_msgs/QuaternionStamped) and ``rotor_speeds`` (sensor_msgs/JointState, for the
scheduling variable Omega_d). Output with the same stamp: ``torque``
(geometry_msgs/WrenchStamped, torque = (U2, U3, U4) N m).

All of quad_mpc.config.MpcConfig are parameters; a change builds a new MPC (the new
problem is checked first: Nu > Np, negative weights, ... are refused with the reason) and
warns when one of its steps takes longer than its sample time. ``~/reset``
(std_srvs/Trigger) forgets the warm start, for reproducible episodes. A solver failure is
answered with the fallback of quad_mpc.mpc and counted in /diagnostics as a fault (not as
refused input), never a crash. The node itself is quad_core.loop_nodes.AttitudeLoopNode,
as for every attitude loop.
"""
from __future__ import annotations

from quad_core.loop_nodes import loop_factory, loop_main
from quad_mpc.loops import MPC

make_node = loop_factory(MPC)   # what a container builds
main = loop_main(MPC)


if __name__ == "__main__":
    main()

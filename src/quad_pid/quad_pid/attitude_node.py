"""``attitude`` node of quad_pid: the cascaded PID attitude loop (quad_pid.pid, attitude P
-> rate PID, PX4 style) in the attitude loop's role, on the study's topics
(quad_core.loop_nodes.AttitudeLoopNode):

    ros2 run quad_pid attitude          # node /pid_attitude
    ./quad fly --attitude pid

Gains per body axis, the rate and torque limits, the integrator bound and the model
inertia are declared parameters; ``~/reset`` clears the integrator and the rate memory.
"""
from __future__ import annotations

import math

from quad_core.loop_nodes import loop_factory, loop_main
from quad_core.node_tools import Gain, Param
from quad_pid.pid import PidAttitudeController, PidAttitudeGains

D = PidAttitudeGains()
PARAMS = [
    Param("kp", [float(x) for x in D.kp], "1/s, attitude error -> rate setpoint, per axis "
          "(roll, pitch, yaw; > 0)"),
    Param("yaw_weight", float(D.yaw_weight), "share of the yaw error in the attitude "
          "error (PX4's yaw de-prioritisation)", 1e-3, 1.0),
    Param("rate_p", [float(x) for x in D.rate_p], "1/s, rate error -> angular "
          "acceleration, per axis (> 0)"),
    Param("rate_i", [float(x) for x in D.rate_i], "1/s^2, integral of the rate error, per "
          "axis (>= 0)"),
    Param("rate_d", [float(x) for x in D.rate_d], "measured angular acceleration -> "
          "angular acceleration, per axis (>= 0)"),
    Param("tau_d", float(D.tau_d), "s, low-pass of the measured angular acceleration",
          0.0, 1.0),
    Param("max_rate_deg", [220.0, 220.0, 200.0], "deg/s, limits of the rate setpoint"),
    Param("integral_limit", 0.3, "N m, bound of the rate integrator per axis", 0.0, 1e3),
    Param("ixx", 0.022, "kg m^2, model inertia", 1e-6, 100.0),
    Param("iyy", 0.022, "kg m^2, model inertia", 1e-6, 100.0),
    Param("izz", 0.0439, "kg m^2, model inertia", 1e-6, 100.0),
    Param("torque_max", [2.0, 2.0, 1.0], "N m, bounds on |U2|, |U3|, |U4| (> 0)"),
    Param("feedforward", True, "feed forward the setpoint's rate (from successive "
          "setpoints)"),
]
TUNING = (Gain("kp", 1.0, 20.0, index=(0, 1)), Gain("kp", 0.5, 10.0, index=(2,)),
          Gain("rate_p", 5.0, 80.0, index=(0, 1)), Gain("rate_p", 2.0, 50.0, index=(2,)),
          Gain("rate_i", 0.0, 200.0, index=(0, 1)))


def build(v: dict) -> PidAttitudeController:
    gains = PidAttitudeGains(kp=tuple(v["kp"]), yaw_weight=v["yaw_weight"],
                             rate_p=tuple(v["rate_p"]), rate_i=tuple(v["rate_i"]),
                             rate_d=tuple(v["rate_d"]), tau_d=v["tau_d"])
    return PidAttitudeController((v["ixx"], v["iyy"], v["izz"]), gains,
                                 torque_max=tuple(v["torque_max"]),
                                 max_rate=tuple(math.radians(x) for x in v["max_rate_deg"]),
                                 integral_limit=v["integral_limit"],
                                 feedforward=v["feedforward"])


make_node = loop_factory(__name__, PARAMS, build)   # what a container builds
main = loop_main(make_node)


if __name__ == "__main__":
    main()

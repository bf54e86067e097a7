"""``controller`` node of quad_backstepping: the position loop of Figure 2.

Inputs: ``state`` (nav_msgs/Odometry) and ``reference`` (MultiDOFJointTrajectory), paired
by identical stamps. Outputs, with the same stamp: ``attitude_setpoint``
(geometry_msgs/QuaternionStamped: phi_d, theta_d, psi_d) and ``thrust``
(geometry_msgs/WrenchStamped, force.z = U1). Gains k1..k6 and the limits are parameters
(``ros2 param set /backstepping k1 20.0``); a gain <= 0 is refused with the reason.
``disturbance_observer:=true`` makes the law offset-free (docs/offset_free.md); ``~/reset``
clears the observer's estimate.
The node itself is quad_core.loop_nodes.PositionLoopNode, as for every position loop.
"""
from __future__ import annotations

import math

from quad_backstepping.backstepping import (OBSERVER_BANDWIDTH, OBSERVER_BANDWIDTH_RANGE,
                                            OBSERVER_MAX_ACCEL, OBSERVER_MAX_ACCEL_RANGE,
                                            PAPER_GAINS, BacksteppingController,
                                            BacksteppingLimits, validate_gains)
from quad_core.loop_nodes import loop_factory, loop_main
from quad_core.node_tools import Gain, Param

GAIN_DOC = {1: "z position", 2: "z velocity", 3: "x position", 4: "x velocity",
            5: "y position", 6: "y velocity"}

PARAMS = [Param(f"k{i}", float(PAPER_GAINS[i - 1]),
                f"backstepping gain k{i} ({GAIN_DOC[i]} error), 1/s, must be > 0",
                0.0, 1000.0) for i in range(1, 7)] + [
    Param("mass", 1.8, "kg, vehicle mass the controller assumes", 0.01, 1000.0),
    Param("gravity", 9.81, "m/s^2", 0.1, 100.0),
    Param("max_tilt_deg", 35.0, "deg, tilt limit of the commanded attitude", 1.0, 89.0),
    Param("max_thrust", 33.9, "N, thrust limit (0.9 of the rotors' maximum)", 0.01, 1e4),
    Param("min_vertical_accel", 0.5, "m/s^2, lower bound on the commanded A_z", 0.01, 100.0),
    Param("disturbance_observer", False, "offset-free option: subtract the disturbance "
          "observer's estimate in the backstepping law (false: the paper's law; "
          "docs/offset_free.md)"),
    Param("observer_bandwidth", OBSERVER_BANDWIDTH, "rad/s, bandwidth L of the disturbance "
          "observer (two first-order lags in series)", *OBSERVER_BANDWIDTH_RANGE),
    Param("observer_max_accel", OBSERVER_MAX_ACCEL, "m/s^2, bound on each component of the "
          "estimated disturbance acceleration", *OBSERVER_MAX_ACCEL_RANGE),
]


# What the GA may tune (./quad tune), within its declared range: (k1, k2) act on z, (k3, k4)
# on x, (k5, k6) on y (the study's per-axis GAs).
TUNING = tuple(Gain(f"k{i}", 0.5, 30.0, "zzxxyy"[i - 1]) for i in range(1, 7))


def build(v: dict) -> BacksteppingController:
    gains = validate_gains([v[f"k{i}"] for i in range(1, 7)])
    limits = BacksteppingLimits(max_tilt=math.radians(v["max_tilt_deg"]),
                                max_thrust=v["max_thrust"],
                                min_vertical_accel=v["min_vertical_accel"])
    return BacksteppingController(v["mass"], v["gravity"], gains, limits,
                                  disturbance_observer=v["disturbance_observer"],
                                  observer_bandwidth=v["observer_bandwidth"],
                                  observer_max_accel=v["observer_max_accel"])


make_node = loop_factory(__name__, PARAMS, build)   # what a container builds
main = loop_main(make_node)


if __name__ == "__main__":
    main()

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
from quad_core.node_tools import Gain, Param
from quad_se3.geometric import SE3AttitudeController, SE3AttitudeGains

D = SE3AttitudeGains()
AXES = ("roll", "pitch", "yaw")
PARAMS = [Param(f"kr_{a}", float(D.kR[i]), f"N m/rad, attitude error gain about {a}, > 0",
                0.0, 1e4) for i, a in enumerate(AXES)] + [
    Param(f"kw_{a}", float(D.kW[i]), f"N m s/rad, rate error gain about {a}, > 0", 0.0, 1e4)
    for i, a in enumerate(AXES)] + [
    Param("ixx", 0.022, "kg m^2, model inertia", 1e-6, 100.0),
    Param("iyy", 0.022, "kg m^2, model inertia", 1e-6, 100.0),
    Param("izz", 0.0439, "kg m^2, model inertia", 1e-6, 100.0),
    Param("torque_max", [2.0, 2.0, 1.0], "N m, bounds on |U2|, |U3|, |U4| (> 0)"),
    Param("feedforward", True, "feed forward the setpoint's rate and acceleration "
          "(from successive setpoints)"),
]
TUNING = tuple(Gain(f"kr_{a}", 0.05, 5.0) for a in AXES) + \
    tuple(Gain(f"kw_{a}", 0.01, 1.0) for a in AXES)


def build(v: dict) -> SE3AttitudeController:
    gains = SE3AttitudeGains(kR=tuple(v[f"kr_{a}"] for a in AXES),
                             kW=tuple(v[f"kw_{a}"] for a in AXES))
    return SE3AttitudeController((v["ixx"], v["iyy"], v["izz"]), gains,
                                 torque_max=tuple(v["torque_max"]),
                                 feedforward=v["feedforward"])


make_node = loop_factory(__name__, PARAMS, build)   # what a container builds
main = loop_main(make_node)


if __name__ == "__main__":
    main()

"""``position`` node of quad_se3: the SE(3) geometric position loop (quad_se3.geometric) in
the position loop's role, on the study's topics (quad_core.loop_nodes.PositionLoopNode):

    ros2 run quad_se3 position          # node /se3_position
    ./quad fly --position se3

Gains per axis (kx_*, kv_*: accelerations per m and per m/s of error, 1/s^2 and 1/s) and
the limits are declared parameters; a set that the law refuses is refused with the reason.
"""
from __future__ import annotations

import math

from quad_core.loop_nodes import loop_factory, loop_main
from quad_core.node_tools import Gain, Param
from quad_se3.geometric import SE3PositionController, SE3PositionGains

D = SE3PositionGains()
AXES = "xyz"
PARAMS = [Param(f"kx_{a}", float(D.kx[i]), f"1/s^2, position gain on the {a} error "
                "(per kg of mass), > 0", 0.0, 1e4) for i, a in enumerate(AXES)] + [
    Param(f"kv_{a}", float(D.kv[i]), f"1/s, velocity gain on the {a} error (per kg of "
          "mass), > 0", 0.0, 1e4) for i, a in enumerate(AXES)] + [
    Param("mass", 1.8, "kg, vehicle mass the controller assumes", 0.01, 1000.0),
    Param("gravity", 9.81, "m/s^2", 0.1, 100.0),
    Param("max_tilt_deg", 35.0, "deg, tilt limit of the commanded attitude", 1.0, 89.0),
    Param("max_thrust", 33.9, "N, thrust limit (0.9 of the rotors' maximum)", 0.01, 1e4),
]
TUNING = tuple(Gain(f"kx_{a}", 0.5, 60.0, a) for a in AXES) + \
    tuple(Gain(f"kv_{a}", 0.5, 30.0, a) for a in AXES)


def build(v: dict) -> SE3PositionController:
    gains = SE3PositionGains(kx=tuple(v[f"kx_{a}"] for a in AXES),
                             kv=tuple(v[f"kv_{a}"] for a in AXES))
    return SE3PositionController(v["mass"], v["gravity"], gains,
                                 max_tilt=math.radians(v["max_tilt_deg"]),
                                 max_thrust=v["max_thrust"])


make_node = loop_factory(__name__, PARAMS, build)   # what a container builds
main = loop_main(make_node)


if __name__ == "__main__":
    main()

"""``position`` node of quad_pid: the cascaded PID position loop (quad_pid.pid, PX4 style)
in the position loop's role, on the study's topics (quad_core.loop_nodes.PositionLoopNode):

    ros2 run quad_pid position          # node /pid_position
    ./quad fly --position pid

Gains (position P, velocity PID, horizontal and vertical apart), the velocity and tilt
limits and the integrator bound are declared parameters; ``~/reset`` clears the integrator.
"""
from __future__ import annotations

from dataclasses import fields
import math

from quad_core.loop_nodes import loop_factory, loop_main
from quad_core.node_tools import Gain, Param
from quad_pid.pid import PidPositionController, PidPositionGains

D = PidPositionGains()
_DOC = {"kp": "1/s, position error -> velocity setpoint", "kv": "1/s, velocity error -> "
        "acceleration", "ki": "1/s^2, integral of the velocity error -> acceleration",
        "kd": "acceleration error -> acceleration", "tau": "s, low-pass of the measured "
        "acceleration"}
PARAMS = [Param(f.name, float(getattr(D, f.name)), _DOC[f.name.split("_")[0]]
                + (", horizontal" if f.name.endswith("_xy") else
                   ", vertical" if f.name.endswith("_z") else ""), 0.0, 1e4)
          for f in fields(PidPositionGains)] + [
    Param("mass", 1.8, "kg, vehicle mass the controller assumes", 0.01, 1000.0),
    Param("gravity", 9.81, "m/s^2", 0.1, 100.0),
    Param("max_tilt_deg", 35.0, "deg, tilt limit of the commanded attitude", 1.0, 89.0),
    Param("max_thrust", 33.9, "N, thrust limit (0.9 of the rotors' maximum)", 0.01, 1e4),
    Param("max_velocity_xy", 3.0, "m/s, limit of the horizontal velocity setpoint", 0.01, 100.0),
    Param("max_velocity_z", 2.0, "m/s, limit of the vertical velocity setpoint", 0.01, 100.0),
    Param("integral_limit", 3.0, "m/s^2, bound of the velocity integrator", 0.0, 100.0),
]
TUNING = (Gain("kp_xy", 0.2, 10.0), Gain("kp_z", 0.2, 10.0), Gain("kv_xy", 0.5, 20.0),
          Gain("kv_z", 0.5, 20.0), Gain("ki_xy", 0.0, 60.0), Gain("ki_z", 0.0, 60.0))


def build(v: dict) -> PidPositionController:
    gains = PidPositionGains(**{f.name: v[f.name] for f in fields(PidPositionGains)})
    return PidPositionController(v["mass"], v["gravity"], gains,
                                 max_tilt=math.radians(v["max_tilt_deg"]),
                                 max_thrust=v["max_thrust"],
                                 max_velocity_xy=v["max_velocity_xy"],
                                 max_velocity_z=v["max_velocity_z"],
                                 integral_limit=v["integral_limit"])


make_node = loop_factory(__name__, PARAMS, build)   # what a container builds
main = loop_main(make_node)


if __name__ == "__main__":
    main()

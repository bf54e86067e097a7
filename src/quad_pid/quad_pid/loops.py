"""The cascaded PID loops as the graph's registry sees them (entry points ``pid_position``
and ``pid_attitude`` of group quad_core.loops in setup.py): their parameters, the laws they
make and the gains the GA may tune. ROS-free."""
from __future__ import annotations

from dataclasses import dataclass, fields
import math

from quad_core.contract import ATTITUDE_LOOP, POSITION_LOOP, Loop
from quad_core.params import Gain, param
from quad_pid.pid import (PidAttitudeController, PidAttitudeGains, PidPositionController,
                          PidPositionGains)

_P, _A = PidPositionGains(), PidAttitudeGains()
_DOC = {"kp": "1/s, position error -> velocity setpoint", "kv": "1/s, velocity error -> "
        "acceleration", "ki": "1/s^2, integral of the velocity error -> acceleration",
        "kd": "acceleration error -> acceleration", "tau": "s, low-pass of the measured "
        "acceleration"}


def _gain(name: str):
    """A field of PidPositionGains as a parameter (its default and its unit)."""
    where = ", horizontal" if name.endswith("_xy") else ", vertical" if name.endswith("_z") \
        else ""
    return param(float(getattr(_P, name)), _DOC[name.split("_")[0]] + where, 0.0, 1e4)


@dataclass(frozen=True)
class PidPositionParams:
    """Position P and velocity PID gains (horizontal and vertical apart), the velocity and
    tilt limits and the integrator bound."""

    kp_xy: float = _gain("kp_xy")
    kp_z: float = _gain("kp_z")
    kv_xy: float = _gain("kv_xy")
    kv_z: float = _gain("kv_z")
    ki_xy: float = _gain("ki_xy")
    ki_z: float = _gain("ki_z")
    kd_xy: float = _gain("kd_xy")
    kd_z: float = _gain("kd_z")
    tau_d: float = _gain("tau_d")
    mass: float = param(1.8, "kg, vehicle mass the controller assumes", 0.01, 1000.0)
    gravity: float = param(9.81, "m/s^2", 0.1, 100.0)
    max_tilt_deg: float = param(35.0, "deg, tilt limit of the commanded attitude", 1.0, 89.0)
    max_thrust: float = param(33.9, "N, thrust limit (0.9 of the rotors' maximum)", 0.01, 1e4)
    max_velocity_xy: float = param(3.0, "m/s, limit of the horizontal velocity setpoint",
                                   0.01, 100.0)
    max_velocity_z: float = param(2.0, "m/s, limit of the vertical velocity setpoint",
                                  0.01, 100.0)
    integral_limit: float = param(3.0, "m/s^2, bound of the velocity integrator", 0.0, 100.0)


def build_position(p: PidPositionParams) -> PidPositionController:
    gains = PidPositionGains(**{f.name: getattr(p, f.name) for f in fields(PidPositionGains)})
    return PidPositionController(p.mass, p.gravity, gains,
                                 max_tilt=math.radians(p.max_tilt_deg),
                                 max_thrust=p.max_thrust,
                                 max_velocity_xy=p.max_velocity_xy,
                                 max_velocity_z=p.max_velocity_z,
                                 integral_limit=p.integral_limit)


@dataclass(frozen=True)
class PidAttitudeParams:
    """Gains per body axis, the rate and torque limits, the integrator bound and the model
    inertia."""

    kp: tuple = param(list(_A.kp), "1/s, attitude error -> rate setpoint, per axis (roll, "
                      "pitch, yaw; > 0)")
    yaw_weight: float = param(float(_A.yaw_weight), "share of the yaw error in the "
                              "attitude error (PX4's yaw de-prioritisation)", 1e-3, 1.0)
    rate_p: tuple = param(list(_A.rate_p), "1/s, rate error -> angular acceleration, per "
                          "axis (> 0)")
    rate_i: tuple = param(list(_A.rate_i), "1/s^2, integral of the rate error, per axis "
                          "(>= 0)")
    rate_d: tuple = param(list(_A.rate_d), "measured angular acceleration -> angular "
                          "acceleration, per axis (>= 0)")
    tau_d: float = param(float(_A.tau_d), "s, low-pass of the measured angular "
                         "acceleration", 0.0, 1.0)
    max_rate_deg: tuple = param([220.0, 220.0, 200.0], "deg/s, limits of the rate setpoint")
    integral_limit: float = param(0.3, "N m, bound of the rate integrator per axis", 0.0, 1e3)
    ixx: float = param(0.022, "kg m^2, model inertia", 1e-6, 100.0)
    iyy: float = param(0.022, "kg m^2, model inertia", 1e-6, 100.0)
    izz: float = param(0.0439, "kg m^2, model inertia", 1e-6, 100.0)
    torque_max: tuple = param([2.0, 2.0, 1.0], "N m, bounds on |U2|, |U3|, |U4| (> 0)")
    feedforward: bool = param(True, "feed forward the setpoint's rate (from successive "
                              "setpoints)")


def build_attitude(p: PidAttitudeParams) -> PidAttitudeController:
    gains = PidAttitudeGains(kp=p.kp, yaw_weight=p.yaw_weight, rate_p=p.rate_p,
                             rate_i=p.rate_i, rate_d=p.rate_d, tau_d=p.tau_d)
    return PidAttitudeController((p.ixx, p.iyy, p.izz), gains, torque_max=p.torque_max,
                                 max_rate=tuple(math.radians(x) for x in p.max_rate_deg),
                                 integral_limit=p.integral_limit, feedforward=p.feedforward)


POSITION = Loop(POSITION_LOOP, "pid", "quad_pid", "position", "pid_position",
                PidPositionParams, build_position,
                (Gain("kp_xy", 0.2, 10.0), Gain("kp_z", 0.2, 10.0), Gain("kv_xy", 0.5, 20.0),
                 Gain("kv_z", 0.5, 20.0), Gain("ki_xy", 0.0, 60.0), Gain("ki_z", 0.0, 60.0)))
ATTITUDE = Loop(ATTITUDE_LOOP, "pid", "quad_pid", "attitude", "pid_attitude",
                PidAttitudeParams, build_attitude,
                (Gain("kp", 1.0, 20.0, index=(0, 1)), Gain("kp", 0.5, 10.0, index=(2,)),
                 Gain("rate_p", 5.0, 80.0, index=(0, 1)), Gain("rate_p", 2.0, 50.0, index=(2,)),
                 Gain("rate_i", 0.0, 200.0, index=(0, 1))))

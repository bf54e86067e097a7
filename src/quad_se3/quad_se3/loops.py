"""The SE(3) geometric loops as the graph's registry sees them (entry points
``se3_position`` and ``se3_attitude`` of group quad_core.loops in setup.py): their
parameters, the laws they make and the gains the GA may tune. ROS-free."""
from __future__ import annotations

from dataclasses import dataclass
import math

from quad_core.contract import ATTITUDE_LOOP, POSITION_LOOP, Loop
from quad_core.disturbance import bandwidth_param, max_accel_param, observer_args
from quad_core.params import Gain, param
from quad_se3.geometric import (FF_MAX_ACCEL, FF_MAX_RATE, SE3AttitudeController,
                                SE3AttitudeGains, SE3PositionController, SE3PositionGains)

_P, _A = SE3PositionGains(), SE3AttitudeGains()


def _kx(i: int):
    return param(float(_P.kx[i]), f"1/s^2, position gain on the {'xyz'[i]} error (per kg "
                 "of mass), > 0", 0.0, 1e4)


def _kv(i: int):
    return param(float(_P.kv[i]), f"1/s, velocity gain on the {'xyz'[i]} error (per kg of "
                 "mass), > 0", 0.0, 1e4)


@dataclass(frozen=True)
class SE3PositionParams:
    """Gains per axis (accelerations per m and per m/s of error) and the limits."""

    kx_x: float = _kx(0)
    kx_y: float = _kx(1)
    kx_z: float = _kx(2)
    kv_x: float = _kv(0)
    kv_y: float = _kv(1)
    kv_z: float = _kv(2)
    mass: float = param(1.8, "kg, vehicle mass the controller assumes", 0.01, 1000.0)
    gravity: float = param(9.81, "m/s^2", 0.1, 100.0)
    max_tilt_deg: float = param(35.0, "deg, tilt limit of the commanded attitude", 1.0, 89.0)
    max_thrust: float = param(33.9, "N, thrust limit (0.9 of the rotors' maximum)", 0.01, 1e4)
    disturbance_observer: bool = param(
        True, "offset-free: subtract the disturbance observer's estimate of the unmodelled "
        "acceleration (wind, mass error) from the desired force (docs/se3.md)")
    observer_bandwidth: float = bandwidth_param()
    observer_max_accel: float = max_accel_param()

def build_position(p: SE3PositionParams) -> SE3PositionController:
    gains = SE3PositionGains(kx=(p.kx_x, p.kx_y, p.kx_z), kv=(p.kv_x, p.kv_y, p.kv_z))
    return SE3PositionController(p.mass, p.gravity, gains,
                                 max_tilt=math.radians(p.max_tilt_deg),
                                 max_thrust=p.max_thrust, **observer_args(p))


AXES = ("roll", "pitch", "yaw")


def _kr(i: int):
    return param(float(_A.kR[i]), f"N m/rad, attitude error gain about {AXES[i]}, > 0",
                 0.0, 1e4)


def _kw(i: int):
    return param(float(_A.kW[i]), f"N m s/rad, rate error gain about {AXES[i]}, > 0",
                 0.0, 1e4)


@dataclass(frozen=True)
class SE3AttitudeParams:
    """Gains per body axis, the model inertia and the torque bounds."""

    kr_roll: float = _kr(0)
    kr_pitch: float = _kr(1)
    kr_yaw: float = _kr(2)
    kw_roll: float = _kw(0)
    kw_pitch: float = _kw(1)
    kw_yaw: float = _kw(2)
    ixx: float = param(0.022, "kg m^2, model inertia", 1e-6, 100.0)
    iyy: float = param(0.022, "kg m^2, model inertia", 1e-6, 100.0)
    izz: float = param(0.0439, "kg m^2, model inertia", 1e-6, 100.0)
    torque_max: tuple = param([2.0, 2.0, 1.0], "N m, bounds on |U2|, |U3|, |U4| (> 0)")
    feedforward: bool = param(True, "feed forward the setpoint's rate and acceleration "
                              "(from successive setpoints)")
    feedforward_max_rate: float = param(FF_MAX_RATE, "rad/s, bound on each component of "
                                        "the fed-forward setpoint rate", 0.01, 1e4)
    feedforward_max_accel: float = param(FF_MAX_ACCEL, "rad/s^2, bound on each component "
                                         "of the fed-forward setpoint acceleration",
                                         0.01, 1e6)


def build_attitude(p: SE3AttitudeParams) -> SE3AttitudeController:
    gains = SE3AttitudeGains(kR=(p.kr_roll, p.kr_pitch, p.kr_yaw),
                             kW=(p.kw_roll, p.kw_pitch, p.kw_yaw))
    return SE3AttitudeController((p.ixx, p.iyy, p.izz), gains, torque_max=p.torque_max,
                                 feedforward=p.feedforward,
                                 feedforward_max_rate=p.feedforward_max_rate,
                                 feedforward_max_accel=p.feedforward_max_accel)


POSITION = Loop(POSITION_LOOP, "se3", "quad_se3", "position", "se3_position",
                SE3PositionParams, build_position,
                tuple(Gain(f"kx_{a}", 0.5, 60.0, a) for a in "xyz")
                + tuple(Gain(f"kv_{a}", 0.5, 30.0, a) for a in "xyz"))
ATTITUDE = Loop(ATTITUDE_LOOP, "se3", "quad_se3", "attitude", "se3_attitude",
                SE3AttitudeParams, build_attitude,
                tuple(Gain(f"kr_{a}", 0.05, 5.0) for a in AXES)
                + tuple(Gain(f"kw_{a}", 0.01, 1.0) for a in AXES))

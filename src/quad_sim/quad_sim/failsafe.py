"""Onboard failsafe of the plant in real-time mode (ROS-free).

When the controllers fall silent, what a flight controller's own failsafe would do: level
the attitude (PD on roll and pitch, damping on the yaw rate), hold altitude for
``hold_time`` s, then descend at ``descent_rate`` m/s. Thrust is tilt-compensated and
clipped; torques are clipped to ``max_torque``.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from quad_core.types import VehicleState


@dataclass
class Failsafe:
    mass: float
    gravity: float
    inertia: tuple                 # (Ixx, Iyy, Izz), kg m^2
    max_thrust: float              # N
    hold_time: float = 1.0         # s of altitude hold before the descent
    descent_rate: float = 0.5      # m/s
    attitude_bandwidth: float = 8.0  # rad/s, natural frequency of the levelling
    velocity_gain: float = 2.0     # 1/s, vertical speed loop
    max_torque: float = 0.5        # N m

    def command(self, state: VehicleState, t_in_failsafe: float) -> tuple:
        """(U1, U2, U3, U4) that levels the vehicle and lets it down gently."""
        phi, theta, _ = state.euler()
        p, q, r = state.omega
        wn = self.attitude_bandwidth
        ixx, iyy, izz = self.inertia
        clip = lambda v: max(-self.max_torque, min(self.max_torque, v))  # noqa: E731
        u2 = clip(-ixx * (wn * wn * phi + 2.0 * wn * p))
        u3 = clip(-iyy * (wn * wn * theta + 2.0 * wn * q))
        u4 = clip(-izz * 2.0 * wn * r)
        vz_target = 0.0 if t_in_failsafe < self.hold_time else -self.descent_rate
        az = self.velocity_gain * (vz_target - state.velocity[2])
        tilt_cos = max(0.5, math.cos(phi) * math.cos(theta))
        u1 = self.mass * (self.gravity + az) / tilt_cos
        return (max(0.0, min(self.max_thrust, u1)), u2, u3, u4)

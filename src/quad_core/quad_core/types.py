"""The state and reference types that cross every boundary of the stack.

Units are SI; frames follow REP-103: world ENU (z up), body FLU. Angles in rad.
These are plain data holders so the control code stays ROS-free; the node files
convert them to and from ROS messages (:mod:`quad_core.messages`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

from quad_core.rotation import body_rates_to_euler_rates, quat_to_euler


@dataclass
class VehicleState:
    """Full rigid-body state of the vehicle at time ``t``.

    t: s (simulated time); position: m, world; velocity: m/s, world;
    quat: (w, x, y, z) body-to-world; omega: (p, q, r) rad/s, body.
    """

    t: float = 0.0
    position: tuple = (0.0, 0.0, 0.0)
    velocity: tuple = (0.0, 0.0, 0.0)
    quat: tuple = (1.0, 0.0, 0.0, 0.0)
    omega: tuple = (0.0, 0.0, 0.0)

    def euler(self) -> tuple:
        """(phi, theta, psi), ZYX, rad."""
        return quat_to_euler(*self.quat)

    def euler_rates(self, euler: tuple | None = None) -> tuple:
        """(phi_dot, theta_dot, psi_dot), rad/s, from the body rates through T(phi, theta);
        ``euler``: this state's :meth:`euler`, if already at hand."""
        phi, theta, _ = euler or self.euler()
        return body_rates_to_euler_rates(phi, theta, *self.omega)

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (*self.position, *self.velocity, *self.quat,
                                               *self.omega))


@dataclass
class Reference:
    """A flat-output reference sample at time ``t`` (s, simulated).

    position m, velocity m/s, acceleration m/s^2 (world ENU); yaw rad; yaw_rate rad/s.
    """

    t: float = 0.0
    position: tuple = (0.0, 0.0, 0.0)
    velocity: tuple = (0.0, 0.0, 0.0)
    acceleration: tuple = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    yaw_rate: float = 0.0

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (*self.position, *self.velocity,
                                               *self.acceleration, self.yaw, self.yaw_rate))


@dataclass
class AttitudeCommand:
    """Output of the position loop (Figure 2): desired attitude (rad) and thrust U1 (N).

    ``saturated`` names the limits that were active ("tilt", "thrust", "descent").
    """

    t: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    thrust: float = 0.0
    saturated: tuple = field(default_factory=tuple)


@dataclass
class TorqueCommand:
    """Output of the attitude loop: body torques (U2, U3, U4), N m; ``status`` of the solve."""

    t: float = 0.0
    torque: tuple = (0.0, 0.0, 0.0)
    status: str = "solved"

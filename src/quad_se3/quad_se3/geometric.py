"""Geometric tracking control on SE(3): Lee, Leok & McClamroch, "Geometric tracking control
of a quadrotor UAV on SE(3)", CDC 2010, written for this stack's frames (world ENU, z up;
body FLU; thrust along +b3; derivation and sign changes: docs/se3.md).

Position loop (what the study's backstepping does: state + reference -> attitude setpoint,
U1), with e_x = p - p_d, e_v = v - v_d:

    F   = -kx e_x - kv e_v + m g e3 + m a_d          desired force, world frame
    b3d = F / |F|,  b1c = (cos psi_d, sin psi_d, 0)
    b2d = b3d x b1c / |b3d x b1c|,  b1d = b2d x b3d,  R_d = [b1d b2d b3d]
    U1  = F . R e3                                   (the force along the current b3)

The tilt of F is limited to ``max_tilt`` by scaling its horizontal part (altitude keeps
priority) and |F| to ``max_thrust``, as the backstepping loop does.

Offset-free (``disturbance_observer``, on by default): F gains -m d_hat, the estimate of
the unmodelled acceleration (wind over the true mass, a wrong model mass) by the stack's
disturbance observer (quad_core.disturbance, docs/offset_free.md), so a constant force or
mass error leaves no steady error (docs/se3.md derives it). Off: Lee et al.'s law exactly.

Attitude loop (what the study's LPV-MPC does: attitude setpoint -> torques U2..U4):

    e_R = vee(R_d^T R - R^T R_d) / 2
    e_W = W - R^T R_d W_d
    M   = -kR e_R - kW e_W + W x J W - J (hat(W) R^T R_d W_d - R^T R_d W_d_dot)

with W_d and W_d_dot from successive setpoints (the graph sends R_d, not its rate). Lee et
al. (Proposition 1) prove exponential stability of the attitude error dynamics for an
initial error Psi(R, R_d) < 2 (any error but a 180 deg flip) and a bounded rate error.

ROS-free; numpy only.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from quad_core.disturbance import BANDWIDTH, MAX_ACCEL, OffsetFree
from quad_core.rotation import quat_to_matrix
from quad_core.so3 import euler_zyx, matrix_zyx, rotation_rate, vee
from quad_core.types import AttitudeCommand, Reference, VehicleState

E3 = np.array([0.0, 0.0, 1.0])


def attitude_error(R: np.ndarray, Rd: np.ndarray) -> tuple:
    """(e_R, Psi): the attitude error vector and the configuration error function
    Psi = tr(I - R_d^T R) / 2 in [0, 2]."""
    A = Rd.T @ R
    return vee(A), 0.5 * (3.0 - np.trace(A))        # vee(A) = vee(A - A^T) / 2


def _positive3(name: str, v) -> np.ndarray:
    v = np.asarray(v, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ValueError(f"{name} must be three positive finite numbers, got {v.tolist()}")
    return v


@dataclass
class SE3PositionGains:
    kx: tuple = (6.0, 6.0, 8.0)        # N/m per kg of mass (an acceleration gain, 1/s^2)
    kv: tuple = (4.0, 4.0, 5.0)        # N s/m per kg (1/s)


class SE3PositionController(OffsetFree):
    """(state, reference) -> AttitudeCommand (R_d as ZYX angles, U1), like the study's
    position loop, so it flies with any attitude loop of the graph."""

    def __init__(self, mass: float, gravity: float, gains: SE3PositionGains | None = None,
                 max_tilt: float = math.radians(35.0), max_thrust: float = 33.9, *,
                 disturbance_observer: bool = True, observer_bandwidth: float = BANDWIDTH,
                 observer_max_accel: float = MAX_ACCEL):
        if not (mass > 0.0 and gravity > 0.0):
            raise ValueError("mass and gravity must be positive")
        if not 0.0 < max_tilt < math.pi / 2:
            raise ValueError(f"max_tilt must be in (0, pi/2) rad, got {max_tilt}")
        if not max_thrust > mass * gravity:
            raise ValueError(f"max_thrust {max_thrust} N must exceed the weight "
                             f"{mass * gravity:.3f} N")
        g = gains or SE3PositionGains()
        self.kx = _positive3("kx", g.kx)
        self.kv = _positive3("kv", g.kv)
        self.mass, self.gravity = mass, gravity
        self.max_tilt, self.max_thrust = max_tilt, max_thrust
        self._attach_observer(disturbance_observer, observer_bandwidth, observer_max_accel,
                              gravity)

    def desired_force(self, state: VehicleState, ref: Reference, d_hat=None) -> tuple:
        """(F, saturated): the limited desired force in the world frame; ``d_hat``: the
        disturbance estimate to cancel (m/s^2, world; None: Lee et al.'s law)."""
        m = self.mass
        ex = np.subtract(state.position, ref.position)
        ev = np.subtract(state.velocity, ref.velocity)
        a = -self.kx * ex - self.kv * ev + np.asarray(ref.acceleration)
        if d_hat is not None:
            a = a - np.asarray(d_hat)
        F = m * a + m * self.gravity * E3
        sat = []
        fz = max(F[2], 0.05 * m * self.gravity)
        if fz != F[2]:
            sat.append("descent")
        h = math.hypot(F[0], F[1])
        h_max = fz * math.tan(self.max_tilt)
        if fz >= self.max_thrust:
            fz, h_max = self.max_thrust, 0.0
        else:
            h_max = min(h_max, math.sqrt(self.max_thrust ** 2 - fz ** 2))
        fx, fy = F[0], F[1]
        if h > h_max:
            sat.append("tilt")
            fx, fy = (fx * h_max / h, fy * h_max / h) if h > 0.0 else (0.0, 0.0)
        return np.array([fx, fy, fz]), tuple(sat)

    def update(self, state: VehicleState, ref: Reference) -> AttitudeCommand:
        if not self.observer.enabled:
            return self._command(state, ref, None)
        return self.observed(state, ref.t, lambda d: self._command(state, ref, d))

    def _command(self, state: VehicleState, ref: Reference, d_hat) -> AttitudeCommand:
        F, sat = self.desired_force(state, ref, d_hat)
        b3d = F / np.linalg.norm(F)
        b1c = np.array([math.cos(ref.yaw), math.sin(ref.yaw), 0.0])
        b2d = np.cross(b3d, b1c)
        b2d /= np.linalg.norm(b2d)             # |b3d x b1c| > 0: the tilt is below 90 deg
        b1d = np.cross(b2d, b3d)
        Rd = np.column_stack([b1d, b2d, b3d])
        R = np.array(quat_to_matrix(*state.quat))
        u1 = max(0.0, float(F @ R[:, 2]))
        roll, pitch, yaw = euler_zyx(Rd)
        return AttitudeCommand(ref.t, roll, pitch, yaw, u1, sat)


# Bounds on the attitude law's feed-forward of the setpoint's rate (rad/s) and
# acceleration (rad/s^2), per body axis: 5 rad/s is beyond what the figure-8 and the helix
# ask; 50 rad/s^2 times the roll inertia is half the roll torque bound.
FF_MAX_RATE, FF_MAX_ACCEL = 5.0, 50.0


@dataclass
class SE3AttitudeGains:
    kR: tuple = (0.8, 0.8, 0.4)        # N m / rad
    kW: tuple = (0.15, 0.15, 0.2)      # N m s / rad (damping ratios ~0.6 and ~0.75)


class SE3AttitudeController:
    """(attitude setpoint, state) -> torques (U2, U3, U4), like the study's attitude loop."""

    def __init__(self, inertia=(0.022, 0.022, 0.0439), gains: SE3AttitudeGains | None = None,
                 torque_max=(2.0, 2.0, 1.0), feedforward: bool = True,
                 feedforward_max_rate: float = FF_MAX_RATE,
                 feedforward_max_accel: float = FF_MAX_ACCEL):
        self.J = np.diag(_positive3("inertia", inertia))
        g = gains or SE3AttitudeGains()
        self.kR = _positive3("kR", g.kR)
        self.kW = _positive3("kW", g.kW)
        self.torque_max = _positive3("torque_max", torque_max)
        self.feedforward = feedforward
        if not (feedforward_max_rate > 0.0 and feedforward_max_accel > 0.0):
            raise ValueError("the feed-forward bounds must be positive")
        self.ff_max_rate, self.ff_max_accel = feedforward_max_rate, feedforward_max_accel
        self.reset()

    def reset(self) -> None:
        self._prev = None                  # (t, R_d, W_d) of the last setpoint

    def desired_rates(self, t: float, Rd: np.ndarray) -> tuple:
        """(W_d, W_d_dot) from this and the previous setpoint (zero at the first, or after
        a gap of more than 0.5 s), each component bounded by ``ff_max_rate`` and
        ``ff_max_accel``: a setpoint that jumps (the position loop's tilt limit engaging,
        its saturated start) would otherwise feed forward rates of tens of rad/s and
        accelerations of thousands of rad/s^2, which with a model 20 % off the vehicle
        tumbles it (docs/se3.md). A smooth setpoint stays far inside the bounds."""
        Wd, dWd = np.zeros(3), np.zeros(3)
        if self.feedforward and self._prev is not None:
            t0, Rd0, Wd0 = self._prev
            dt = t - t0
            if 0.0 < dt <= 0.5:
                Wd = np.clip(rotation_rate(Rd0, Rd, dt), -self.ff_max_rate, self.ff_max_rate)
                dWd = np.clip((Wd - Wd0) / dt, -self.ff_max_accel, self.ff_max_accel)
        self._prev = (t, Rd, Wd)
        return Wd, dWd

    def torque(self, t: float, state: VehicleState, setpoint, omega_d: float = 0.0):
        """The attitude loop's step on the graph's inputs (quad_core.loop_nodes): the
        measured state, the setpoint (roll, pitch, yaw); omega_d is not used."""
        return self.update(t, np.array(quat_to_matrix(*state.quat)), state.omega,
                           matrix_zyx(*setpoint))

    def update(self, t: float, R: np.ndarray, W, Rd: np.ndarray) -> np.ndarray:
        W = np.asarray(W, dtype=float)
        Wd, dWd = self.desired_rates(t, Rd)
        RtRd = R.T @ Rd
        e_R = -vee(RtRd)                     # vee(R_d^T R), R_d^T R = (R^T R_d)^T
        Wd_b = RtRd @ Wd                     # the desired rate in the body frame
        e_W = W - Wd_b
        J = self.J
        M = (-self.kR * e_R - self.kW * e_W + np.cross(W, J @ W)
             - J @ (np.cross(W, Wd_b) - RtRd @ dWd))
        return np.clip(M, -self.torque_max, self.torque_max)

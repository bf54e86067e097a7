"""PX4-style cascaded PID control, written for this stack's frames (world ENU, z up; body
FLU; thrust along +b3; derivation, defaults and measurements: docs/pid.md).

Position loop (what the study's backstepping does: state + reference -> attitude setpoint,
U1), per axis with the gains of its group (xy or z):

    v_sp = v_d + kp (p_d - p)                              limited: |v_sp,xy| <= max_velocity_xy,
                                                           |v_sp,z| <= max_velocity_z
    e_v  = v_sp - v
    a_sp = a_d + kv e_v + I + kd (a_d - a_hat)             a_hat: low-passed dv/dt
    I   <- clamp(I + ki e_v dt, +-integral_limit)          unless the axis saturates
    F    = m (a_sp + g e3)                                 limited: F_z >= 0.05 m g (descent),
                                                           tilt <= max_tilt, |F| <= max_thrust
    b3d  = F / |F|,  y_c = (-sin psi_d, cos psi_d, 0)
    b1d  = y_c x b3d / |y_c x b3d|,  b2d = b3d x b1d,  R_d = [b1d b2d b3d]
    U1   = F . R e3

The derivative acts on the velocity error with the reference acceleration standing in for
the derivative of v_sp: no kick when the position error steps. R_d's ZYX yaw is psi_d exactly.

Attitude loop (what the study's LPV-MPC does: attitude setpoint -> torques U2..U4):

    R_red = Rot(R e3 -> R_d e3) R                          the tilt part of the setpoint
    R_red^T R_d = Rz(alpha),  R_d' = R_red Rz(w alpha)     yaw kept at the weight w
    q_e  = quat(R^T R_d') with q_e,w >= 0,  e = 2 vec(q_e) = 2 sin(theta/2) n
    W_sp = kp' e + R^T R_d W_d                             kp' = (kp_roll, kp_pitch, kp_yaw / w),
                                                           limited per axis to max_rate
    e_W  = W_sp - W
    M    = J (rate_p e_W - rate_d W_dot_hat) + I + W x J W, clipped per axis to torque_max
    I   <- clamp(I + J rate_i e_W dt, +-integral_limit)    unless the axis saturates

W_d is the body rate that takes the previous setpoint to this one over the step (the graph
sends R_d, not its rate). Both loops take their step dt from successive times; the first
call, a repeated time and a gap of more than MAX_GAP s neither integrate nor differentiate.

Anti-windup is conditional integration: an axis whose output is limited does not integrate
an error that would drive it further into the limit; the integrator is also clamped.

ROS-free; numpy only.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
import math

import numpy as np

from quad_core.rotation import quat_to_matrix
from quad_core.so3 import euler_zyx, hat, matrix_zyx, rotation_rate
from quad_core.types import AttitudeCommand, Reference, VehicleState

E3 = np.array([0.0, 0.0, 1.0])
MAX_GAP = 0.5           # s: a longer pause between two updates restarts the time-based terms
DESCENT_FLOOR = 0.05    # F_z >= DESCENT_FLOOR m g: rotors cannot pull down


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation matrix R, with w >= 0 (Shepperd's method:
    the largest of the four squared components is taken from the diagonal)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    k = int(np.argmax((tr, R[0, 0], R[1, 1], R[2, 2])))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = np.array([s / 4.0, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s,
                      (R[1, 0] - R[0, 1]) / s])
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, s / 4.0, (R[0, 1] + R[1, 0]) / s,
                      (R[0, 2] + R[2, 0]) / s])
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, s / 4.0,
                      (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s,
                      (R[1, 2] + R[2, 1]) / s, s / 4.0])
    return -q if q[0] < 0.0 else q


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def body_z_to_attitude(b3: np.ndarray, yaw: float) -> np.ndarray:
    """R_d = [b1 b2 b3] with the unit thrust axis b3 and the ZYX yaw ``yaw``: b1 is normal to
    y_c = (-sin yaw, cos yaw, 0), so its horizontal part points along (cos yaw, sin yaw)
    (PX4's bodyzToAttitude). Defined for a tilt below 90 deg."""
    y_c = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    b1 = np.cross(y_c, b3)
    b1 /= np.linalg.norm(b1)
    return np.column_stack([b1, np.cross(b3, b1), b3])


def _check(name: str, v, positive: bool = True) -> float:
    v = float(v)
    if not (math.isfinite(v) and (v > 0.0 if positive else v >= 0.0)):
        kind = "positive" if positive else "non-negative"
        raise ValueError(f"{name} must be a {kind} finite number, got {v}")
    return v


def _check3(name: str, v, positive: bool = True) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"{name} must be three numbers, got {a.tolist()}")
    for i, x in enumerate(a):
        _check(f"{name}[{i}]", x, positive)
    return a


class _Clock:
    """The step since the previous update: 0 on the first call, on a repeated or earlier
    time and after a gap of more than MAX_GAP (``restart`` then tells the caller to drop
    its derivative memory)."""

    def __init__(self):
        self.t = None

    def step(self, t: float) -> tuple:
        """(dt, restart)."""
        t0, self.t = self.t, t
        if t0 is None or t - t0 > MAX_GAP:
            return 0.0, True
        if t <= t0:
            self.t = t0
            return 0.0, False
        return t - t0, False


class _Derivative:
    """d x / dt by backward difference, low-passed with time constant ``tau`` (s):
    y <- y + dt / (tau + dt) (dx/dt - y)."""

    def __init__(self, tau: float):
        self.tau = tau
        self.reset()

    def reset(self) -> None:
        self.x, self.y = None, np.zeros(3)

    def update(self, x: np.ndarray, dt: float, restart: bool) -> np.ndarray:
        if restart:
            self.x, self.y = x, np.zeros(3)
        elif dt > 0.0:
            self.y = self.y + dt / (self.tau + dt) * ((x - self.x) / dt - self.y)
            self.x = x
        return self.y


def _integrate(integral: np.ndarray, rate: np.ndarray, dt: float, cut: np.ndarray,
               bound: float) -> np.ndarray:
    """Conditional integration: integral + rate dt, except on the axes where the limit cut
    the output (cut = raw - limited output) and rate has the sign of the cut, i.e. where
    integrating would drive the output further into its limit; then clamped to +-bound."""
    frozen = rate * cut > 0.0
    return np.clip(integral + np.where(frozen, 0.0, rate * dt), -bound, bound)


@dataclass
class PidPositionGains:
    """Gains of the position loop, horizontal (xy, both axes alike) and vertical (z)."""

    kp_xy: float = 3.0      # 1/s: horizontal position error (m) -> velocity setpoint (m/s)
    kp_z: float = 3.0       # 1/s: vertical
    kv_xy: float = 7.0      # 1/s: horizontal velocity error (m/s) -> acceleration (m/s^2)
    kv_z: float = 9.0       # 1/s: vertical
    ki_xy: float = 18.0     # 1/s^2: integral of the horizontal velocity error -> acceleration
    ki_z: float = 24.0      # 1/s^2: vertical
    kd_xy: float = 0.0      # 1: acceleration error (m/s^2) -> acceleration, horizontal
    kd_z: float = 0.0       # 1: vertical
    tau_d: float = 0.02     # s: time constant of the low-pass on the measured acceleration


class PidPositionController:
    """(state, reference) -> AttitudeCommand (R_d as ZYX angles, U1), like the study's
    position loop, so it flies with any attitude loop of the graph.

    ``saturated`` names the active limits: "velocity" (the velocity setpoint), "descent"
    (the F_z floor), "tilt" and "thrust" (the horizontal part of F cut by max_tilt or by
    max_thrust; "thrust" also when F_z alone reaches max_thrust).

    Limits: max_tilt rad, max_thrust N, max_velocity_xy and max_velocity_z m/s (the
    velocity setpoint), integral_limit m/s^2 (each axis of the integrator).
    """

    def __init__(self, mass: float, gravity: float, gains: PidPositionGains | None = None,
                 max_tilt: float = math.radians(35.0), max_thrust: float = 33.9,
                 max_velocity_xy: float = 3.0, max_velocity_z: float = 2.0,
                 integral_limit: float = 3.0):
        self.mass, self.gravity = _check("mass", mass), _check("gravity", gravity)
        if not (math.isfinite(max_tilt) and 0.0 < max_tilt < math.pi / 2):
            raise ValueError(f"max_tilt must be in (0, pi/2) rad, got {max_tilt}")
        if not (math.isfinite(max_thrust) and max_thrust > mass * gravity):
            raise ValueError(f"max_thrust {max_thrust} N must exceed the weight "
                             f"{mass * gravity:.3f} N")
        self.max_tilt, self.max_thrust = max_tilt, max_thrust
        self.max_velocity_xy = _check("max_velocity_xy", max_velocity_xy)
        self.max_velocity_z = _check("max_velocity_z", max_velocity_z)
        self.integral_limit = _check("integral_limit", integral_limit, positive=False)
        g = gains or PidPositionGains()
        for f in fields(g):
            _check(f.name, getattr(g, f.name),
                   positive=f.name in ("kp_xy", "kp_z", "kv_xy", "kv_z"))
        self.gains = g
        self.kp = np.array([g.kp_xy, g.kp_xy, g.kp_z])
        self.kv = np.array([g.kv_xy, g.kv_xy, g.kv_z])
        self.ki = np.array([g.ki_xy, g.ki_xy, g.ki_z])
        self.kd = np.array([g.kd_xy, g.kd_xy, g.kd_z])
        self._accel = _Derivative(g.tau_d)
        self.reset()

    def reset(self) -> None:
        """Clear the integrator and the derivative memory."""
        self.integral = np.zeros(3)              # m/s^2, world
        self._clock = _Clock()
        self._accel.reset()

    def velocity_setpoint(self, state: VehicleState, ref: Reference) -> tuple:
        """(v_sp, limited): v_d + kp (p_d - p), its horizontal norm and vertical part limited."""
        v_sp = np.add(ref.velocity, self.kp * np.subtract(ref.position, state.position))
        h = math.hypot(v_sp[0], v_sp[1])
        limited = False
        if h > self.max_velocity_xy:
            v_sp[:2] *= self.max_velocity_xy / h
            limited = True
        if abs(v_sp[2]) > self.max_velocity_z:
            v_sp[2] = math.copysign(self.max_velocity_z, v_sp[2])
            limited = True
        return v_sp, limited

    def limit_force(self, F: np.ndarray) -> tuple:
        """(F_limited, saturated names): the descent floor on F_z, F_z at most max_thrust,
        then the horizontal part scaled to the tilt and thrust limits (altitude first)."""
        m, g = self.mass, self.gravity
        sat = []
        fz = F[2]
        if fz < DESCENT_FLOOR * m * g:
            fz = DESCENT_FLOOR * m * g
            sat.append("descent")
        if fz >= self.max_thrust:
            fz = self.max_thrust
            sat.append("thrust")
        h_tilt = fz * math.tan(self.max_tilt)
        h_thrust = math.sqrt(max(0.0, self.max_thrust ** 2 - fz ** 2))
        h_max = min(h_tilt, h_thrust)
        fx, fy = F[0], F[1]
        h = math.hypot(fx, fy)
        if h > h_max:
            name = "tilt" if h_tilt < h_thrust else "thrust"
            if name not in sat:
                sat.append(name)
            fx, fy = fx * h_max / h, fy * h_max / h
        return np.array([fx, fy, fz]), tuple(sat)

    def update(self, state: VehicleState, ref: Reference) -> AttitudeCommand:
        """One step at t = ref.t: the attitude setpoint and U1, then the integrator."""
        dt, restart = self._clock.step(ref.t)
        v = np.asarray(state.velocity, dtype=float)
        a_d = np.asarray(ref.acceleration, dtype=float)
        v_sp, v_limited = self.velocity_setpoint(state, ref)
        e_v = v_sp - v
        a_hat = self._accel.update(v, dt, restart)
        a_sp = a_d + self.kv * e_v + self.integral + self.kd * (a_d - a_hat)
        F_raw = self.mass * (a_sp + self.gravity * E3)
        F, sat = self.limit_force(F_raw)
        if dt > 0.0:
            self.integral = _integrate(self.integral, self.ki * e_v, dt, F_raw - F,
                                       self.integral_limit)
        Rd = body_z_to_attitude(F / np.linalg.norm(F), ref.yaw)
        R = np.array(quat_to_matrix(*state.quat))
        roll, pitch, yaw = euler_zyx(Rd)
        u1 = max(0.0, float(F @ R[:, 2]))
        return AttitudeCommand(ref.t, roll, pitch, yaw, u1,
                               (("velocity",) if v_limited else ()) + sat)


@dataclass
class PidAttitudeGains:
    """Gains of the attitude loop, per body axis (roll, pitch, yaw)."""

    kp: tuple = (6.5, 6.5, 2.8)            # 1/s: attitude error (rad) -> rate setpoint (rad/s)
    yaw_weight: float = 0.4                # in (0, 1]: share of the yaw error in R_d'
    rate_p: tuple = (25.0, 25.0, 15.0)     # 1/s: rate error (rad/s) -> angular accel (rad/s^2)
    rate_i: tuple = (50.0, 50.0, 20.0)     # 1/s^2: integral of the rate error -> angular accel
    rate_d: tuple = (0.0, 0.0, 0.0)        # 1: measured angular accel -> angular accel
    tau_d: float = 0.01                    # s: time constant of the low-pass on dW/dt


class PidAttitudeController:
    """(attitude setpoint, state) -> torques (U2, U3, U4), like the study's attitude loop;
    the signature of quad_se3's SE3AttitudeController.

    Limits per body axis: torque_max N m (the output), max_rate rad/s (the rate setpoint),
    integral_limit N m (the integrator). ``feedforward=False`` drops R^T R_d W_d.
    """

    def __init__(self, inertia=(0.022, 0.022, 0.0439), gains: PidAttitudeGains | None = None,
                 torque_max=(2.0, 2.0, 1.0),
                 max_rate=(math.radians(220.0), math.radians(220.0), math.radians(200.0)),
                 integral_limit: float = 0.3, feedforward: bool = True):
        self.J = _check3("inertia", inertia)
        self.torque_max = _check3("torque_max", torque_max)
        self.max_rate = _check3("max_rate", max_rate)
        self.integral_limit = _check("integral_limit", integral_limit, positive=False)
        g = gains or PidAttitudeGains()
        self.kp = _check3("kp", g.kp)
        w = float(g.yaw_weight)
        if not (math.isfinite(w) and 0.0 < w <= 1.0):
            raise ValueError(f"yaw_weight must be in (0, 1], got {w}")
        self.yaw_weight = w
        self.kp_weighted = self.kp * (1.0, 1.0, 1.0 / w)     # kp' of the docstring
        self.rate_p = _check3("rate_p", g.rate_p)
        self.rate_i = _check3("rate_i", g.rate_i, positive=False)
        self.rate_d = _check3("rate_d", g.rate_d, positive=False)
        self.gains = g
        self.feedforward = feedforward
        self._rate_dot = _Derivative(_check("tau_d", g.tau_d, positive=False))
        self.reset()

    def reset(self) -> None:
        """Clear the integrator, the derivative memory and the previous setpoint."""
        self.integral = np.zeros(3)              # N m, body
        self._clock = _Clock()
        self._rate_dot.reset()
        self._prev_Rd = None

    def attitude_error(self, R: np.ndarray, Rd: np.ndarray) -> np.ndarray:
        """e = 2 sin(theta/2) n of R^T R_d', R_d' the setpoint with its yaw part weighted by
        yaw_weight after the thrust axis is aligned (body frame, rad for small errors). With
        b3 and b3d opposite the reduction is undefined and the full error is used (PX4)."""
        z, zd = R[:, 2], Rd[:, 2]
        c = float(z @ zd)
        if c > -1.0 + 1e-9:
            K = hat(np.cross(z, zd))
            R_red = (np.eye(3) + K + K @ K / (1.0 + c)) @ R        # Rodrigues: z -> zd
            mix = R_red.T @ Rd                                       # Rz(alpha)
            Rd = R_red @ rot_z(self.yaw_weight * math.atan2(mix[1, 0], mix[0, 0]))
        return 2.0 * quat_from_matrix(R.T @ Rd)[1:]

    def setpoint_rate(self, dt: float, Rd: np.ndarray) -> np.ndarray:
        """W_d: the body rate (setpoint frame) from the previous setpoint to this one."""
        Rd0, self._prev_Rd = self._prev_Rd, Rd
        if not (self.feedforward and dt > 0.0 and Rd0 is not None):
            return np.zeros(3)
        return rotation_rate(Rd0, Rd, dt)

    def rate_setpoint(self, dt: float, R: np.ndarray, Rd: np.ndarray) -> np.ndarray:
        """W_sp = kp' e + R^T R_d W_d, limited per axis to max_rate (body frame, rad/s)."""
        W_sp = self.kp_weighted * self.attitude_error(R, Rd)
        if self.feedforward:
            W_sp = W_sp + R.T @ Rd @ self.setpoint_rate(dt, Rd)
        return np.clip(W_sp, -self.max_rate, self.max_rate)

    def torque(self, t: float, state: VehicleState, setpoint, omega_d: float = 0.0):
        """The attitude loop's step on the graph's inputs (quad_core.loop_nodes): the
        measured state, the setpoint (roll, pitch, yaw); omega_d is not used."""
        return self.update(t, np.array(quat_to_matrix(*state.quat)), state.omega,
                           matrix_zyx(*setpoint))

    def update(self, t: float, R: np.ndarray, W, Rd: np.ndarray) -> np.ndarray:
        """One step at t: R body-to-world, W body rates (rad/s), R_d the setpoint; returns
        the torques (U2, U3, U4) in N m, clipped to torque_max."""
        dt, restart = self._clock.step(t)
        W = np.asarray(W, dtype=float)
        e_W = self.rate_setpoint(dt, R, Rd) - W
        W_dot = self._rate_dot.update(W, dt, restart)
        J = self.J
        M_raw = J * (self.rate_p * e_W - self.rate_d * W_dot) + self.integral \
            + np.cross(W, J * W)
        M = np.clip(M_raw, -self.torque_max, self.torque_max)
        if dt > 0.0:
            self.integral = _integrate(self.integral, J * self.rate_i * e_W, dt, M_raw - M,
                                       self.integral_limit)
        return M

"""Error-state Kalman filter on position, velocity, attitude, gyro bias and accelerometer
bias, propagated on the IMU and corrected on a pose (ROS-free; docs/estimator.md §2-§4).

Nominal state: p, v (world, m, m/s), q (w, x, y, z) body to world, b_g (rad/s), b_a (m/s^2).
Error state (15): dx = (dp, dv, dtheta, db_g, db_a) with q_true = q (x) Exp(dtheta) (a
body-frame attitude error). One propagation step over dt with the mean body rate w and the
specific force a of the interval (quad_sim.sensors):

    w^ = w - b_g,  a^ = a - b_a,  phi = w^ dt
    q+ = q (x) Exp(phi)
    v+ = v + (R_mid a^ - g e_z) dt,        R_mid = R Exp(phi / 2)
    p+ = p + v dt + (R_mid a^ - g e_z) dt^2 / 2

:func:`transition` is the exact Jacobian of this map in the error state (tested against
central differences); the IMU's white noise enters like the biases, so its noise Jacobian
is the bias columns of the transition.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

P, V, TH, BG, BA = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15))
N = 15
E_Z = np.array([0.0, 0.0, 1.0])


def hat(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def so3_exp(v) -> np.ndarray:
    """Rotation matrix Exp(v) of the rotation vector v (Rodrigues)."""
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    K = hat(v)
    if a < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + math.sin(a) / a * K + (1.0 - math.cos(a)) / (a * a) * K @ K


def right_jacobian(v) -> np.ndarray:
    """J_r(v): Exp(v + d) = Exp(v) Exp(J_r(v) d) to first order in d."""
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    K = hat(v)
    if a < 1e-6:
        return np.eye(3) - 0.5 * K + K @ K / 6.0
    return (np.eye(3) - (1.0 - math.cos(a)) / (a * a) * K
            + (a - math.sin(a)) / (a ** 3) * K @ K)


def quat_exp(v) -> np.ndarray:
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if a < 1e-12:
        return np.array([1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]])
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), s * v[0], s * v[1], s * v[2]])


def quat_log(q) -> np.ndarray:
    """The rotation vector of the unit quaternion q (angle in [0, pi])."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return 2.0 * np.array([x, y, z])
    return 2.0 * math.atan2(s, w) / s * np.array([x, y, z])


def quat_mul(a, b) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def quat_conj(q) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@dataclass
class Nominal:
    p: np.ndarray
    v: np.ndarray
    q: np.ndarray
    bg: np.ndarray
    ba: np.ndarray

    def copy(self) -> "Nominal":
        return Nominal(self.p.copy(), self.v.copy(), self.q.copy(), self.bg.copy(),
                       self.ba.copy())

    def plus(self, dx) -> "Nominal":
        """x (+) dx: the state whose error from x is dx."""
        q = quat_mul(self.q, quat_exp(dx[TH]))
        return Nominal(self.p + dx[P], self.v + dx[V], q / np.linalg.norm(q),
                       self.bg + dx[BG], self.ba + dx[BA])

    def minus(self, other: "Nominal") -> np.ndarray:
        """self (-) other: dx with other (+) dx = self."""
        return np.concatenate([self.p - other.p, self.v - other.v,
                               quat_log(quat_mul(quat_conj(other.q), self.q)),
                               self.bg - other.bg, self.ba - other.ba])


def propagate(x: Nominal, gyro, accel, dt: float, g: float) -> Nominal:
    """The nominal state after dt with the interval's mean body rate and specific force."""
    phi = (np.asarray(gyro) - x.bg) * dt
    a = np.asarray(accel) - x.ba
    R_mid = quat_matrix(quat_mul(x.q, quat_exp(0.5 * phi)))
    acc = R_mid @ a - g * E_Z
    q = quat_mul(x.q, quat_exp(phi))
    return Nominal(x.p + x.v * dt + 0.5 * dt * dt * acc, x.v + acc * dt,
                   q / np.linalg.norm(q), x.bg.copy(), x.ba.copy())


def transition(x: Nominal, gyro, accel, dt: float) -> np.ndarray:
    """F = d(dx+)/d(dx) of :func:`propagate` at x (docs/estimator.md §3)."""
    phi = (np.asarray(gyro) - x.bg) * dt
    a = np.asarray(accel) - x.ba
    R_h = so3_exp(0.5 * phi)
    R_mid = quat_matrix(x.q) @ R_h
    Ra = R_mid @ hat(a)
    acc_th = -Ra @ R_h.T                       # d(acceleration)/d(dtheta)
    acc_bg = Ra @ right_jacobian(0.5 * phi) * (0.5 * dt)
    acc_ba = -R_mid
    F = np.eye(N)
    F[P, V] = dt * np.eye(3)
    for cols, blk in ((TH, acc_th), (BG, acc_bg), (BA, acc_ba)):
        F[V, cols] = blk * dt
        F[P, cols] = blk * (0.5 * dt * dt)
    F[TH, TH] = so3_exp(phi).T
    F[TH, BG] = -right_jacobian(phi) * dt
    return F


def process_noise(F: np.ndarray, dt: float, gyro_density: float, accel_density: float,
                  gyro_walk: float, accel_walk: float) -> np.ndarray:
    """Q of one step: white IMU noise of std density/sqrt(dt) entering p, v and theta like
    the biases (columns BG, BA of F without their identity rows: noise is not a bias), and
    the biases' random walks (variance walk^2 dt)."""
    Gg, Ga = F[:, BG].copy(), F[:, BA].copy()
    Gg[9:], Ga[9:] = 0.0, 0.0
    Q = (gyro_density ** 2 / dt) * Gg @ Gg.T + (accel_density ** 2 / dt) * Ga @ Ga.T
    Q[BG, BG] += gyro_walk ** 2 * dt * np.eye(3)
    Q[BA, BA] += accel_walk ** 2 * dt * np.eye(3)
    return Q


# The pose measures dp and dtheta: r = (p_m - p, Log(q^-1 (x) q_m)) = H dx + noise.
H_POSE = np.zeros((6, N))
H_POSE[0:3, P] = np.eye(3)
H_POSE[3:6, TH] = np.eye(3)


def pose_residual(x: Nominal, position, quat) -> np.ndarray:
    return np.concatenate([np.asarray(position) - x.p,
                           quat_log(quat_mul(quat_conj(x.q), np.asarray(quat)))])


def correct(x: Nominal, Pm: np.ndarray, r: np.ndarray, Rm: np.ndarray, gate: float):
    """(x, P, nis, accepted): the update with residual r unless its NIS r^T S^-1 r exceeds
    ``gate``. Joseph form; the attitude error is injected and P reset (G = I - [dth/2]x)."""
    S = H_POSE @ Pm @ H_POSE.T + Rm
    Sinv_r = np.linalg.solve(S, r)
    nis = float(r @ Sinv_r)
    if not nis <= gate:
        return x, Pm, nis, False
    K = Pm @ H_POSE.T @ np.linalg.inv(S)
    dx = K @ r
    IKH = np.eye(N) - K @ H_POSE
    Pn = IKH @ Pm @ IKH.T + K @ Rm @ K.T
    G = np.eye(N)
    G[TH, TH] -= 0.5 * hat(dx[TH])
    Pn = G @ Pn @ G.T
    return x.plus(dx), 0.5 * (Pn + Pn.T), nis, True

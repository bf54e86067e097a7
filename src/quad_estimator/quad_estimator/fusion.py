"""The filter of quad_estimator.eskf run on a stream of IMU samples and delayed poses
(ROS-free; docs/estimator.md §4-§5).

One :meth:`DelayedFusion.step` per control step t_k with the IMU sample of t_k and the pose
delivered at t_k (acquired at t_k - latency), if any. The IMU sample of t_k is of the
period that ended at t_k (mean body rate and specific force, quad_sim.sensors): it
propagates the filter from t_(k-1) to t_k. A pose is fused at its acquisition time: the filter keeps the states, the
covariances and the IMU inputs of the last latency / period + 1 steps, applies the update
to the state of the acquisition step and propagates again up to t_k.

Bad input is gated and counted, never fused: a non-finite IMU sample (the previous one is
held), a frozen IMU (bit-identical to the last sample: real noise never repeats), a
non-finite or non-unit pose, a pose whose normalised innovation squared exceeds the gate
(a jump), a pose older than the buffer. :meth:`DelayedFusion.health` says when the filter
is not to be trusted.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

import numpy as np

from quad_estimator import eskf
from quad_estimator.eskf import BA, BG, P, TH, V, Nominal

# chi-square(6) quantile 1 - 1e-6: a consistent filter gates one pose in a million.
NIS_GATE = 35.9


@dataclass(frozen=True)
class FilterSettings:
    """The filter's noise model (1 sigma per axis) and its checks."""

    gyro_noise_density: float      # rad/s/sqrt(Hz)
    gyro_bias_walk: float          # rad/s^2/sqrt(Hz)
    gyro_bias0: float              # rad/s, initial bias uncertainty
    accel_noise_density: float     # m/s^2/sqrt(Hz)
    accel_bias_walk: float         # m/s^3/sqrt(Hz)
    accel_bias0: float             # m/s^2
    position_noise: float          # m, pose
    attitude_noise: float          # rad, pose
    latency: float                 # s, pose acquisition to delivery
    velocity0: float = 0.05        # m/s, initial velocity uncertainty (at rest)
    gravity: float = 9.81          # m/s^2
    gate: float = NIS_GATE         # NIS above which a pose is refused
    max_position_std: float = 0.05  # m: beyond, the filter reports itself unhealthy
    gated_in_a_row: int = 5        # consecutive gated poses that make it unhealthy

    @classmethod
    def from_specs(cls, imu, mocap, gravity: float = 9.81, **kw) -> "FilterSettings":
        """The filter of a quad_sim.sensors ImuSpec and MocapSpec."""
        return cls(imu.gyro_noise_density, imu.gyro_bias_walk, imu.gyro_turn_on_bias,
                   imu.accel_noise_density, imu.accel_bias_walk, imu.accel_turn_on_bias,
                   mocap.position_noise, mocap.attitude_noise, mocap.latency,
                   gravity=gravity, **kw)

    def validate(self) -> None:
        for name, v in vars(self).items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a non-negative finite number, got {v}")
        for name in ("position_noise", "attitude_noise", "velocity0", "gravity", "gate"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name} must be positive")


@dataclass
class Entry:
    t_ns: int
    x: Nominal
    P: np.ndarray
    u: tuple        # (gyro, accel) that propagated the previous entry into this one


@dataclass(frozen=True)
class Estimate:
    t_ns: int
    x: Nominal
    P: np.ndarray
    omega: np.ndarray      # body rates, gyro - b_g (rad/s)


def _finite(*arrays) -> bool:
    return all(np.all(np.isfinite(a)) for a in arrays)


class DelayedFusion:
    def __init__(self, settings: FilterSettings, period: float):
        settings.validate()
        self.cfg = settings
        self.period_ns = round(period * 1e9)
        self.latency_ns = round(settings.latency * 1e9)
        self.reset()

    def reset(self) -> None:
        self.buffer = deque(maxlen=self.latency_ns // self.period_ns + 2)
        self.last_imu = None
        self.counts: dict = {}
        self.gated_run = 0
        self.last_nis = float("nan")
        self.fused = 0

    def _count(self, reason: str) -> None:
        self.counts[reason] = self.counts.get(reason, 0) + 1

    def _initial(self, t_ns: int, pose) -> Entry:
        c = self.cfg
        if pose is None or not self._pose_ok(pose):
            # No pose at the start: the origin, with an uncertainty that says so.
            x = Nominal(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]),
                        np.zeros(3), np.zeros(3))
            sp, sa = 10.0, 1.0
        else:
            q = np.asarray(pose[2], float)
            x = Nominal(np.asarray(pose[1], float), np.zeros(3), q / np.linalg.norm(q),
                        np.zeros(3), np.zeros(3))
            sp, sa = c.position_noise, c.attitude_noise
        sig = np.concatenate([[sp] * 3, [c.velocity0] * 3, [sa] * 3, [c.gyro_bias0] * 3,
                              [c.accel_bias0] * 3])
        return Entry(t_ns, x, np.diag(sig ** 2), (None, None))

    def _imu(self, gyro, accel) -> tuple:
        g, a = np.asarray(gyro, float), np.asarray(accel, float)
        if not _finite(g, a):
            self._count("imu: not finite (previous sample held)")
            return self.last_imu
        if self.last_imu is not None and np.array_equal(g, self.last_imu[0]) \
                and np.array_equal(a, self.last_imu[1]):
            self._count("imu: frozen (sample repeated)")
        return g, a

    def _pose_ok(self, pose) -> bool:
        _, pos, q = pose
        if not _finite(pos, q):
            return False
        return abs(math.sqrt(sum(v * v for v in q)) - 1.0) <= 1e-3

    def step(self, t_ns: int, gyro, accel, pose=None) -> Estimate:
        """The estimate at t_ns; ``pose`` = (acquisition t_ns, position, quat (w,x,y,z))."""
        if self.last_imu is None:
            g, a = np.asarray(gyro, float), np.asarray(accel, float)
            if not _finite(g, a):
                g, a = np.zeros(3), np.array([0.0, 0.0, self.cfg.gravity])
                self._count("imu: not finite (previous sample held)")
            self.buffer.append(self._initial(t_ns, pose))
            self.last_imu = (g, a)
            return self._estimate()
        u = self._imu(gyro, accel)
        self.last_imu = u
        prev = self.buffer[-1]
        self.buffer.append(self._propagated(prev, t_ns, u))
        if pose is not None:
            self._fuse(pose)
        return self._estimate()

    def _propagated(self, prev: Entry, t_ns: int, u) -> Entry:
        c = self.cfg
        dt = (t_ns - prev.t_ns) * 1e-9
        F = eskf.transition(prev.x, u[0], u[1], dt)
        Q = eskf.process_noise(F, dt, c.gyro_noise_density, c.accel_noise_density,
                               c.gyro_bias_walk, c.accel_bias_walk)
        return Entry(t_ns, eskf.propagate(prev.x, u[0], u[1], dt, c.gravity),
                     F @ prev.P @ F.T + Q, u)

    def _fuse(self, pose) -> None:
        if not self._pose_ok(pose):
            self._count("pose: not finite or not a unit quaternion")
            return
        t_a, pos, q = pose
        idx = next((i for i, e in enumerate(self.buffer) if e.t_ns == t_a), None)
        if idx is None:
            self._count("pose: acquired outside the state buffer")
            return
        c = self.cfg
        e = self.buffer[idx]
        Rm = np.diag([c.position_noise ** 2] * 3 + [c.attitude_noise ** 2] * 3)
        r = eskf.pose_residual(e.x, pos, q)
        x, Pn, nis, ok = eskf.correct(e.x, e.P, r, Rm, c.gate)
        self.last_nis = nis
        if not ok:
            self.gated_run += 1
            self._count("pose: innovation beyond the gate")
            return
        self.gated_run = 0
        self.fused += 1
        self.buffer[idx] = Entry(e.t_ns, x, Pn, e.u)
        for i in range(idx + 1, len(self.buffer)):
            self.buffer[i] = self._propagated(self.buffer[i - 1], self.buffer[i].t_ns,
                                              self.buffer[i].u)

    def _estimate(self) -> Estimate:
        e = self.buffer[-1]
        return Estimate(e.t_ns, e.x, e.P, self.last_imu[0] - e.x.bg)

    def health(self) -> tuple:
        """(ok, message, figures): not ok when the position is too uncertain, poses are
        gated in a row, or the IMU gave bad samples."""
        e = self.buffer[-1] if self.buffer else None
        figs = {"fused_poses": self.fused, "nis": f"{self.last_nis:.3g}"}
        if e is None:
            return False, "not initialised", figs
        sd = np.sqrt(np.diag(e.P))
        for name, sl in (("position", P), ("velocity", V), ("attitude", TH),
                         ("gyro_bias", BG), ("accel_bias", BA)):
            figs[f"std_{name}"] = f"{np.max(sd[sl]):.3g}"
        bad = []
        if not np.max(sd[P]) <= self.cfg.max_position_std:
            bad.append(f"position std {np.max(sd[P]):.3g} m")
        if self.gated_run >= self.cfg.gated_in_a_row:
            bad.append(f"{self.gated_run} poses gated in a row")
        imu_bad = sum(v for k, v in self.counts.items() if k.startswith("imu"))
        if imu_bad:
            bad.append(f"{imu_bad} bad IMU samples")
        return not bad, "; ".join(bad) or "ok", figs


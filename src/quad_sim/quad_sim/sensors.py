"""Sensors of the simulated vehicle (ROS-free): an IMU and a motion-capture pose source.

Seeded and deterministic: the same seed and the same true states give the same samples.
Defaults (docs/estimator.md §1): the IMU of the TDK InvenSense ICM-42688-P datasheet, the
pose source of an OptiTrack PrimeX 13 system. Conventions as docs/model.md §1: world ENU,
body FLU, quaternions (w, x, y, z) body to world.

- :class:`Imu`, one sample per control step at t_k, of the period that ended at t_k (an
  IMU that integrates at a high internal rate and reports delta angles and velocities per
  period, as PX4 takes them): the mean body rate (omega(t_(k-1)) + omega(t_k)) / 2, exact
  while the rate changes linearly over a period of held torques, and the specific force
  f = R^T (a + g e_z) of the wrench held over the period (constant in the body frame
  without drag and wind), each plus a bias (turn-on value + random walk) and white noise. A white noise of density
  N (unit/sqrt(Hz)) sampled every dt has the standard deviation N / sqrt(dt); a bias random
  walk of density S (unit/s/sqrt(Hz)) moves by S sqrt(dt) per sample.
- :class:`Mocap`, frames delivered every ``period`` s from the episode's start, each
  acquired ``latency`` s before its delivery: position plus white noise (m, per axis), attitude
  turned by a small body-frame rotation with white noise (rad, per axis). Before the
  episode's start the vehicle is held at its initial state, so the first frame is delivered
  at the start.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import random

from quad_core.rotation import quat_to_matrix

DEG = math.pi / 180.0
G0 = 9.80665      # m/s^2 per g (datasheet unit)


@dataclass(frozen=True)
class ImuSpec:
    """White noise densities, bias random walks and 1-sigma turn-on biases, per axis."""

    gyro_noise_density: float      # rad/s/sqrt(Hz)
    gyro_bias_walk: float          # rad/s^2/sqrt(Hz)
    gyro_turn_on_bias: float       # rad/s
    accel_noise_density: float     # m/s^2/sqrt(Hz)
    accel_bias_walk: float         # m/s^3/sqrt(Hz)
    accel_turn_on_bias: float      # m/s^2

    def validate(self) -> None:
        for name, v in vars(self).items():
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a non-negative finite number, got {v}")


@dataclass(frozen=True)
class MocapSpec:
    position_noise: float          # m, 1 sigma per axis
    attitude_noise: float          # rad, 1 sigma per body axis
    period: float                  # s between frames
    latency: float                 # s from acquisition to delivery

    def validate(self, control_period: float) -> None:
        for name in ("position_noise", "attitude_noise", "latency"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"pose {name} must be a non-negative finite number, got {v}")
        for name in ("period", "latency"):
            v = getattr(self, name)
            k = v / control_period
            if abs(k - round(k)) > 1e-6 or (name == "period" and round(k) < 1):
                raise ValueError(f"pose {name} ({v} s) must be a whole number (period: >= 1) "
                                 f"of control periods ({control_period} s)")


# TDK InvenSense ICM-42688-P datasheet (DS-000347): gyroscope rate noise spectral density
# 0.0028 deg/s/sqrt(Hz), zero-rate output offset +-0.5 deg/s; accelerometer noise spectral
# density 70 ug/sqrt(Hz), zero-g offset +-20 mg. The datasheet gives no bias random walk:
# the walks are this project's choice (docs/estimator.md §1), the drift of a bias that
# moves by about its turn-on value in an hour.
ICM42688P = ImuSpec(
    gyro_noise_density=0.0028 * DEG, gyro_bias_walk=1.0e-5, gyro_turn_on_bias=0.5 * DEG,
    accel_noise_density=70e-6 * G0, accel_bias_walk=3.0e-4, accel_turn_on_bias=20e-3 * G0)

# OptiTrack PrimeX 13: 3-D accuracy +-0.20 mm (taken as 1 sigma per axis); the attitude of
# a rigid body of markers 0.2 m apart, 0.2 mm / 0.2 m = 1 mrad per axis. Frames at 50 Hz
# (below the 100 Hz control rate, where the IMU samples) and 20 ms from exposure to the
# estimator (camera, solver and the link to the vehicle): two control periods.
PRIMEX13 = MocapSpec(position_noise=0.2e-3, attitude_noise=1.0e-3, period=0.02, latency=0.02)


def quat_mul(a, b) -> tuple:
    """Hamilton product a (x) b of (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def quat_exp(v) -> tuple:
    """The unit quaternion of the rotation vector v (rad): Exp(v)."""
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if a < 1e-12:
        return (1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2])
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), s * v[0], s * v[1], s * v[2])


@dataclass(frozen=True)
class ImuSample:
    t_ns: int
    gyro: tuple        # rad/s, body
    accel: tuple       # m/s^2, body: specific force


@dataclass(frozen=True)
class PoseSample:
    t_ns: int          # acquisition time
    position: tuple    # m, world
    quat: tuple        # (w, x, y, z)


class Imu:
    """Gyroscope and accelerometer at the control rate; :meth:`reset` per episode."""

    def __init__(self, spec: ImuSpec, period: float, seed: int, turn_on_bias: bool = True):
        spec.validate()
        if not period > 0.0:
            raise ValueError(f"IMU period must be positive, got {period}")
        self.spec, self.period, self.seed, self.turn_on = spec, period, seed, turn_on_bias
        self.reset()

    def reset(self) -> None:
        s = self.spec
        self._rng = random.Random(f"imu {self.seed}")
        g = self._rng.gauss
        self.gyro_bias = [g(0.0, s.gyro_turn_on_bias) if self.turn_on else 0.0
                          for _ in range(3)]
        self.accel_bias = [g(0.0, s.accel_turn_on_bias) if self.turn_on else 0.0
                           for _ in range(3)]
        root = math.sqrt(self.period)
        self._sig = (s.gyro_noise_density / root, s.accel_noise_density / root)
        self._walk = (s.gyro_bias_walk * root, s.accel_bias_walk * root)

    def sample(self, t_ns: int, omega, specific_force) -> ImuSample:
        """The sample of t_ns from the true body rates and specific force; the biases then
        take one step of their random walk."""
        g = self._rng.gauss
        sg, sa = self._sig
        gyro = tuple(w + b + g(0.0, sg) for w, b in zip(omega, self.gyro_bias))
        accel = tuple(f + b + g(0.0, sa) for f, b in zip(specific_force, self.accel_bias))
        wg, wa = self._walk
        self.gyro_bias = [b + g(0.0, wg) for b in self.gyro_bias]
        self.accel_bias = [b + g(0.0, wa) for b in self.accel_bias]
        return ImuSample(t_ns, gyro, accel)


class Mocap:
    """Pose frames on a grid from the episode's start, delivered after a fixed latency."""

    def __init__(self, spec: MocapSpec, control_period: float, seed: int):
        spec.validate(control_period)
        self.spec, self.seed = spec, seed
        self.period_ns = round(spec.period * 1e9)
        self.latency_ns = round(spec.latency * 1e9)
        self.step_ns = round(control_period * 1e9)
        self.reset(0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))

    def reset(self, start_ns: int, position, quat) -> None:
        """A new episode from ``start_ns``, the vehicle held at (position, quat) before it."""
        self._rng = random.Random(f"mocap {self.seed}")
        self.start_ns = start_ns
        self._initial = (tuple(position), tuple(quat))
        n = self.latency_ns // self.step_ns + 1
        self._truth = deque(maxlen=n)       # (t_ns, position, quat) of the last steps

    def due(self, t_ns: int) -> bool:
        """A frame is delivered at t_ns (acquired at t_ns - latency): every period from the
        episode's start."""
        return (t_ns - self.start_ns) % self.period_ns == 0

    def step(self, t_ns: int, position, quat) -> PoseSample | None:
        """Give the true pose at t_ns (every control step); the frame delivered at t_ns."""
        self._truth.append((t_ns, tuple(position), tuple(quat)))
        if not self.due(t_ns):
            return None
        t_a = t_ns - self.latency_ns
        pos, q = self._initial
        for t, p, qq in self._truth:
            if t == t_a:
                pos, q = p, qq
        g = self._rng.gauss
        s = self.spec
        noisy = tuple(v + g(0.0, s.position_noise) for v in pos)
        dq = quat_exp([g(0.0, s.attitude_noise) for _ in range(3)])
        return PoseSample(t_a, noisy, quat_mul(q, dq))


def specific_force(state, accel_world, gravity: float) -> tuple:
    """f = R^T (a + g e_z) in the body frame, of the world acceleration a (m/s^2)."""
    R = quat_to_matrix(*state.quat)
    a = (accel_world[0], accel_world[1], accel_world[2] + gravity)
    return tuple(R[0][i] * a[0] + R[1][i] * a[1] + R[2][i] * a[2] for i in range(3))


class SensorSuite:
    """The IMU and the pose source of one plant, sampled once per control step."""

    def __init__(self, imu: Imu, mocap: Mocap):
        self.imu, self.mocap = imu, mocap
        self._omega = None

    def reset(self, start_ns: int, plant) -> None:
        """A new episode from the plant's state (held there before the start)."""
        st = plant.state()
        self.imu.reset()
        self.mocap.reset(start_ns, st.position, st.quat)
        self._omega = st.omega

    def measure(self, t_ns: int, plant) -> tuple:
        """(ImuSample, PoseSample or None) of the plant's true state at t_ns, once per
        control step: the IMU sample is of the period that ended at t_ns."""
        st = plant.state()
        w0 = self._omega if self._omega is not None else st.omega
        mean = tuple(0.5 * (a + b) for a, b in zip(w0, st.omega))
        self._omega = st.omega
        f = specific_force(st, plant.acceleration(), plant.params.gravity)
        return self.imu.sample(t_ns, mean, f), self.mocap.step(t_ns, st.position, st.quat)

"""quad_sim.sensors: IMU noise and bias statistics against the datasheet numbers, the
specific force, the pose source's rate, latency and noise, determinism.

Statistical tolerances come from the sample size: the sample standard deviation of n
Gaussian draws has a relative standard error 1/sqrt(2 (n - 1)); the tests allow 5 of them.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from quad_core.rotation import euler_to_quat
from quad_sim.plant import Plant
from quad_sim.sensors import (DEG, G0, ICM42688P, PRIMEX13, Imu, Mocap, MocapSpec,
                              SensorSuite, quat_mul)
from quad_sim.vehicle import PAPER

DT = 0.01
QUIET = replace(ICM42688P, gyro_bias_walk=0.0, accel_bias_walk=0.0)


def rel_tol(n: int) -> float:
    return 5.0 / math.sqrt(2.0 * (n - 1))


def test_defaults_are_the_datasheet_numbers():
    assert ICM42688P.gyro_noise_density == pytest.approx(0.0028 * math.pi / 180.0)
    assert ICM42688P.accel_noise_density == pytest.approx(70e-6 * 9.80665)
    assert ICM42688P.gyro_turn_on_bias == pytest.approx(0.5 * DEG)
    assert ICM42688P.accel_turn_on_bias == pytest.approx(0.02 * G0)
    assert PRIMEX13.period > DT          # the pose comes slower than the IMU


def test_white_noise_std_is_density_over_root_dt():
    imu = Imu(QUIET, DT, seed=3, turn_on_bias=False)
    n = 20000
    s = np.array([(*x.gyro, *x.accel) for x in
                  (imu.sample(k, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) for k in range(n))])
    sig = np.repeat([QUIET.gyro_noise_density, QUIET.accel_noise_density], 3) / math.sqrt(DT)
    np.testing.assert_allclose(s.std(axis=0, ddof=1) / sig, 1.0, atol=rel_tol(n))
    # zero mean: the standard error of a mean is sigma / sqrt(n)
    assert np.all(np.abs(s.mean(axis=0)) < 5.0 * sig / math.sqrt(n))


def test_bias_random_walk_increments():
    spec = replace(ICM42688P, gyro_noise_density=0.0, accel_noise_density=0.0)
    imu = Imu(spec, DT, seed=4, turn_on_bias=False)
    n = 20000
    b = []
    for k in range(n):
        x = imu.sample(k, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        b.append((*x.gyro, *x.accel))      # the bias of sample k (noise off)
    inc = np.diff(np.array(b), axis=0)
    sig = np.repeat([spec.gyro_bias_walk, spec.accel_bias_walk], 3) * math.sqrt(DT)
    np.testing.assert_allclose(inc.std(axis=0, ddof=1) / sig, 1.0, atol=rel_tol(n - 1))


def test_turn_on_bias_over_seeds():
    seeds = 400
    b = np.array([(*i.gyro_bias, *i.accel_bias) for i in
                  (Imu(ICM42688P, DT, seed=s) for s in range(seeds))])
    n = seeds * 3      # every axis of every seed is one draw
    assert np.std(b[:, :3], ddof=1) / ICM42688P.gyro_turn_on_bias == pytest.approx(
        1.0, abs=rel_tol(n))
    assert np.std(b[:, 3:], ddof=1) / ICM42688P.accel_turn_on_bias == pytest.approx(
        1.0, abs=rel_tol(n))
    assert not np.any(np.array(Imu(ICM42688P, DT, 1, turn_on_bias=False).gyro_bias))


def test_specific_force_at_rest_in_free_fall_and_tilted():
    quiet = replace(QUIET, gyro_noise_density=0.0, accel_noise_density=0.0)
    plant = Plant(PAPER)
    for euler in ((0.0, 0.0, 0.0), (0.3, -0.2, 1.0)):
        plant.reset(position=(0.0, 0.0, 1.0), euler=euler)
        suite = SensorSuite(Imu(quiet, DT, 0, turn_on_bias=False), Mocap(PRIMEX13, DT, 0))
        suite.reset(0, plant)
        imu, _ = suite.measure(0, plant)
        # The hover wrench along body z, whatever the attitude: f = (0, 0, U1/m).
        np.testing.assert_allclose(imu.accel, (0.0, 0.0, PAPER.gravity), atol=1e-12)
        plant.step((0.0, 0.0, 0.0, 0.0), DT)            # rotors off: free fall
        imu, _ = suite.measure(1, plant)
        np.testing.assert_allclose(imu.accel, 0.0, atol=1e-12)
        np.testing.assert_allclose(imu.gyro, plant.s[10:13], atol=0.0)


def _rotation_vector(q):
    w, x, y, z = q
    s = math.sqrt(x * x + y * y + z * z)
    a = 2.0 * math.atan2(s, w)
    return np.zeros(3) if s == 0.0 else np.array([x, y, z]) * a / s


def test_mocap_rate_latency_and_noise():
    spec = PRIMEX13
    mocap = Mocap(spec, DT, seed=5)
    start = 7 * 10_000_000
    q0 = euler_to_quat(0.1, 0.2, 0.3)
    mocap.reset(start, (1.0, 2.0, 3.0), q0)
    frames, pos_err, att_err = [], [], []
    truth = {}
    n_steps = 20000
    for k in range(n_steps):
        t = start + k * 10_000_000
        p = (1.0 + 0.01 * k, 2.0, 3.0 - 0.002 * k)
        q = euler_to_quat(0.1, 0.2, 0.3 + 1e-3 * k)
        truth[t] = (p, q)
        f = mocap.step(t, p, q)
        if f is None:
            continue
        frames.append((t, f.t_ns))
        tp, tq = truth.get(f.t_ns, ((1.0, 2.0, 3.0), q0))
        pos_err.append(np.subtract(f.position, tp))
        qi = (tq[0], -tq[1], -tq[2], -tq[3])
        att_err.append(_rotation_vector(quat_mul(qi, f.quat)))
    step = round(spec.period / DT)
    lat = round(spec.latency * 1e9)
    assert frames[0] == (start, start - lat)           # held before the start: delivered at it
    assert all(b - a == step * 10_000_000 for (a, _), (b, _) in zip(frames, frames[1:]))
    assert all(t - ta == lat for t, ta in frames)
    n = len(pos_err)
    assert n == n_steps // step
    np.testing.assert_allclose(np.std(pos_err, axis=0, ddof=1) / spec.position_noise, 1.0,
                               atol=rel_tol(n))
    np.testing.assert_allclose(np.std(att_err, axis=0, ddof=1) / spec.attitude_noise, 1.0,
                               atol=rel_tol(n))


def test_same_seed_same_samples_other_seed_others():
    def run(seed):
        imu = Imu(ICM42688P, DT, seed)
        return [imu.sample(k, (0.1, 0.2, 0.3), (0.0, 0.0, 9.8)) for k in range(50)]
    assert run(1) == run(1)
    assert run(1) != run(2)


def test_mocap_schedule_must_fit_the_control_period():
    with pytest.raises(ValueError, match="whole number"):
        Mocap(MocapSpec(1e-3, 1e-3, 0.015, 0.02), DT, 0)
    with pytest.raises(ValueError, match="whole number"):
        Mocap(MocapSpec(1e-3, 1e-3, 0.02, 0.005), DT, 0)

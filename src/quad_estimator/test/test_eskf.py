"""quad_estimator.eskf and .fusion: the transition and measurement Jacobians against
central differences, a run on a known trajectory, the filter's consistency (NEES over 20
seeded hover and 20 seeded helix runs), the gating of bad input."""
import math

import numpy as np
import pytest
from scipy.stats import chi2

from quad_estimator import eskf
from quad_estimator.fusion import DelayedFusion, FilterSettings
from quad_estimator.observer import Observer
from quad_sim.sensors import ICM42688P, PRIMEX13
from quad_sim.vehicle import PAPER

RNG = np.random.default_rng(11)
H_FD = 1e-6      # central-difference step: truncation ~h^2, round-off ~eps |x| / h ~ 1e-9


def random_state():
    q = RNG.normal(size=4)
    return eskf.Nominal(RNG.normal(size=3), RNG.normal(size=3), q / np.linalg.norm(q),
                        0.1 * RNG.normal(size=3), 0.3 * RNG.normal(size=3))


@pytest.mark.parametrize("dt", [0.01, 0.05])
def test_transition_is_the_jacobian_of_the_propagation(dt):
    for _ in range(5):
        x = random_state()
        gyro, accel = 3.0 * RNG.normal(size=3), np.array([0.5, -1.0, 9.8]) + RNG.normal(size=3)
        x1 = eskf.propagate(x, gyro, accel, dt, 9.81)
        F = eskf.transition(x, gyro, accel, dt)
        num = np.zeros((15, 15))
        for j in range(15):
            d = np.zeros(15)
            d[j] = H_FD
            up = eskf.propagate(x.plus(d), gyro, accel, dt, 9.81).minus(x1)
            dn = eskf.propagate(x.plus(-d), gyro, accel, dt, 9.81).minus(x1)
            num[:, j] = (up - dn) / (2.0 * H_FD)
        np.testing.assert_allclose(F, num, atol=1e-7 * max(1.0, np.abs(F).max()))


def test_pose_residual_jacobian_is_h():
    x = random_state()
    z = x.plus(1e-3 * RNG.normal(size=15))
    r0 = eskf.pose_residual(x, z.p, z.q)
    num = np.zeros((6, 15))
    for j in range(15):
        d = np.zeros(15)
        d[j] = H_FD
        num[:, j] = -(eskf.pose_residual(x.plus(d), z.p, z.q)
                      - eskf.pose_residual(x.plus(-d), z.p, z.q)) / (2.0 * H_FD)
    # H is the Jacobian at zero residual; at |r| ~ 1e-3 it differs by O(|r|).
    np.testing.assert_allclose(num, eskf.H_POSE, atol=5.0 * np.abs(r0).max())


def test_so3_helpers():
    v = RNG.normal(size=3)
    R = eskf.so3_exp(v)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(R, eskf.quat_matrix(eskf.quat_exp(v)), atol=1e-14)
    np.testing.assert_allclose(eskf.quat_log(eskf.quat_exp(v)), v, atol=1e-12)
    d = 1e-7 * RNG.normal(size=3)
    np.testing.assert_allclose(eskf.so3_exp(v + d), R @ eskf.so3_exp(eskf.right_jacobian(v) @ d),
                               atol=1e-12)


def flight(kind: str, seed: int, duration: float):
    """A flight of the SE(3) loops on the estimate, the truth from the plant."""
    from quad_se3.geometric import SE3AttitudeController, SE3PositionController
    from quad_sim.inprocess import fly
    from quad_sim.plant import Plant
    from quad_trajectory.trajectories import Helix, make_trajectory
    if kind == "hover":
        traj, start = make_trajectory("hover", position=(0.0, 0.0, 1.0),
                                      step_position=(0.0, 0.0, 1.0)), (0.0, 0.0, 1.0)
    else:
        traj, start = Helix(), (0.0, 0.0, -1.0)
    obs = Observer(0.01, seed)
    log = fly(Plant(PAPER), traj, SE3PositionController(PAPER.mass, PAPER.gravity),
              SE3AttitudeController(), duration, 0.01, initial_position=start, observer=obs)
    assert log.outcome == "finished"
    return log, obs


def test_a_helix_on_the_estimate_has_errors_inside_three_sigma():
    log, obs = flight("helix", 3, 8.0)
    e = np.array([r[1] for r in obs.log])
    s3 = np.array([r[3] for r in obs.log])
    outside = np.mean(np.abs(e) > s3)
    # Gaussian: 0.27 % of the samples outside 3 sigma.
    assert outside < 0.01, outside
    late = np.array([r[0] for r in obs.log]) >= 1.0
    print(f"helix: max estimation error after 1 s: position {np.abs(e[late, :3]).max():.2e} m, "
          f"velocity {np.abs(e[late, 3:6]).max():.2e} m/s, attitude "
          f"{np.abs(e[late, 6:]).max():.2e} rad; outside 3 sigma {outside:.2%}")
    # The pose source's noise is 0.2 mm and 1 mrad per frame: the filter does better.
    assert np.abs(e[late, :3]).max() < 3.0 * PRIMEX13.position_noise
    assert np.abs(e[late, 6:]).max() < 3.0 * PRIMEX13.attitude_noise
    assert np.all(log.max_error_after(5.0) < 0.01)


@pytest.mark.parametrize("kind", ["hover", "helix"])
def test_average_nees_inside_the_95_percent_bounds(kind):
    runs, dof = 20, 3
    ne = np.array([[r[2] for r in flight(kind, seed, 6.0)[1].log] for seed in range(runs)])
    avg = ne.mean(axis=0)                 # (steps, 3): the 20-run average at each step
    lo, hi = chi2.ppf(0.025, runs * dof) / runs, chi2.ppf(0.975, runs * dof) / runs
    mean = avg.mean(axis=0)
    inside = np.mean((avg >= lo) & (avg <= hi), axis=0)
    print(f"{kind}: average NEES (position, velocity, attitude) {np.round(mean, 3)}, "
          f"95 % bounds [{lo:.3f}, {hi:.3f}] (chi2 of {runs * dof} dof / {runs}); "
          f"steps inside {np.round(inside, 3)}")
    assert np.all((mean >= lo) & (mean <= hi)), mean


def settings():
    return FilterSettings.from_specs(ICM42688P, PRIMEX13, gravity=PAPER.gravity)


def test_bad_input_is_gated_and_counted():
    f = DelayedFusion(settings(), 0.01)
    at_rest = ([0.0, 0.0, 0.0], [0.0, 0.0, PAPER.gravity])
    f.step(0, *at_rest, (-20_000_000, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)))
    noisy = lambda: (1e-4 * RNG.normal(size=3), [0.0, 0.0, PAPER.gravity] + 1e-3 * RNG.normal(size=3))  # noqa
    f.step(10_000_000, *noisy())
    f.step(20_000_000, *noisy(), (0, (0.0, 0.0, 1.5), (1.0, 0.0, 0.0, 0.0)))   # a 0.5 m jump
    assert f.counts == {"pose: innovation beyond the gate": 1}
    est = f.step(30_000_000, [math.nan] * 3, [0.0, 0.0, 9.81])
    assert f.counts["imu: not finite (previous sample held)"] == 1
    assert np.all(np.isfinite(est.x.p)) and abs(est.x.p[2] - 1.0) < 1e-3
    g, a = noisy()
    f.step(40_000_000, g, a, (20_000_000, (0.0, 0.0, math.nan), (1.0, 0.0, 0.0, 0.0)))
    f.step(50_000_000, g, a)
    assert f.counts["pose: not finite or not a unit quaternion"] == 1
    assert f.counts["imu: frozen (sample repeated)"] == 1
    ok, message, _ = f.health()
    assert not ok and "bad IMU samples" in message
    f.step(60_000_000, *noisy(), (-1_000_000_000, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)))
    assert f.counts["pose: acquired outside the state buffer"] == 1


def test_the_delayed_pose_is_fused_at_its_acquisition_time():
    """A pose of t_a fused late gives the estimate that fusing it at t_a in time gives."""
    c = settings()
    late = DelayedFusion(c, 0.01)
    imu = [(1e-3 * RNG.normal(size=3), [0.1, 0.0, PAPER.gravity] + 1e-2 * RNG.normal(size=3))
           for _ in range(6)]
    pose0 = (-20_000_000, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0))
    pose = (10_000_000, (0.003, -0.002, 1.001), tuple(eskf.quat_exp([1e-3, 0.0, 2e-3])))
    for k, (g, a) in enumerate(imu):
        est_late = late.step(k * 10_000_000, g, a, pose0 if k == 0 else
                             (pose if k == 3 else None))
    from dataclasses import replace
    now = DelayedFusion(replace(c, latency=0.0), 0.01)
    for k, (g, a) in enumerate(imu):
        est_now = now.step(k * 10_000_000, g, a, pose0 if k == 0 else
                           (pose if k == 1 else None))
    np.testing.assert_allclose(est_late.x.minus(est_now.x), 0.0, atol=1e-12)
    np.testing.assert_allclose(est_late.P, est_now.P, atol=1e-15)

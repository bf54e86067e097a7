"""quad_sim.plant: hover, outcomes, saturation, determinism, motor lag, wind."""
import math

import numpy as np
import pytest

from quad_sim.plant import Disturbances, Outcome, Plant
from quad_sim.vehicle import PAPER

MG = PAPER.mass * PAPER.gravity
HOVER = (MG, 0.0, 0.0, 0.0)


def run(plant, cmd, seconds, period=0.01):
    out = Outcome.RUNNING
    for _ in range(int(round(seconds / period))):
        out = plant.step(cmd, period)
        if out != Outcome.RUNNING:
            break
    return out


def test_hover_command_holds_position():
    plant = Plant(PAPER)
    plant.reset(position=(1.0, -2.0, 3.0), euler=(0.0, 0.0, 0.7))
    assert run(plant, HOVER, 5.0) == Outcome.RUNNING
    assert plant.t == pytest.approx(5.0)
    np.testing.assert_allclose(plant.s[0:3], (1.0, -2.0, 3.0), atol=1e-6)
    np.testing.assert_allclose(plant.s[3:6], 0.0, atol=1e-6)
    assert plant.tilt() < 1e-9
    assert not plant.saturated
    assert plant.applied[0] == pytest.approx(MG, rel=1e-12)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
@pytest.mark.parametrize("index", [0, 1, 3])
def test_non_finite_command_raises(bad, index):
    plant = Plant(PAPER)
    cmd = list(HOVER)
    cmd[index] = bad
    s_before = list(plant.s)
    with pytest.raises(ValueError):
        plant.step(tuple(cmd), 0.01)
    assert plant.s == s_before          # nothing was integrated
    assert plant.t == 0.0


def test_huge_torque_tumbles_and_outcome_is_sticky():
    plant = Plant(PAPER)
    plant.reset(position=(0.0, 0.0, 10.0))
    out = run(plant, (MG, 1.0e3, 0.0, 0.0), 3.0)
    assert out == Outcome.TUMBLED
    assert plant.tilt() > math.pi / 2
    t = plant.t
    s = list(plant.s)
    assert plant.step(HOVER, 0.01) == Outcome.TUMBLED
    assert plant.t == t and plant.s == s


def test_flying_far_is_flew_away():
    plant = Plant(PAPER, max_distance=5.0)
    out = run(plant, (PAPER.max_thrust(), 0.0, 0.0, 0.0), 3.0)
    assert out == Outcome.FLEW_AWAY
    assert math.dist(plant.s[0:3], (0, 0, 0)) > 5.0
    # ... but not much farther: it is caught within one control period.
    assert math.dist(plant.s[0:3], (0, 0, 0)) < 5.5


def test_exploding_state_is_diverged():
    plant = Plant(PAPER)
    plant.reset(omega=(1e200, 1e200, 0.0))
    assert plant.step(HOVER, 0.01) == Outcome.DIVERGED


def test_thrust_beyond_max_saturates():
    plant = Plant(PAPER)
    plant.step((MG, 0.0, 0.0, 0.0), 0.01)
    assert not plant.saturated
    plant.reset()
    plant.step((2.0 * PAPER.max_thrust(), 0.0, 0.0, 0.0), 0.01)
    assert plant.saturated
    assert plant.omega == pytest.approx((PAPER.omega_max,) * 4, rel=1e-12)
    assert plant.applied[0] == pytest.approx(PAPER.max_thrust(), rel=1e-12)
    # The vehicle feels the clipped thrust, not the command.
    a = (PAPER.max_thrust() - MG) / PAPER.mass
    assert plant.s[5] == pytest.approx(a * 0.01, rel=1e-9)


def _flight(seed, steps=100):
    d = Disturbances(gust_std=1.0, position_noise=0.01, velocity_noise=0.01,
                     attitude_noise=0.001, rate_noise=0.01, seed=seed)
    plant = Plant(PAPER, d)
    plant.reset(position=(0.0, 0.0, 2.0))
    states, meas = [], []
    for _ in range(steps):
        plant.step(HOVER, 0.01)
        states.append(list(plant.s))
        m = plant.measure()
        meas.append((*m.position, *m.velocity, *m.quat, *m.omega))
    return np.array(states), np.array(meas)


def test_disturbances_are_deterministic_per_seed():
    s1, m1 = _flight(7)
    s2, m2 = _flight(7)
    assert np.array_equal(s1, s2)
    assert np.array_equal(m1, m2)
    s3, m3 = _flight(8)
    assert not np.allclose(s1, s3)
    assert not np.allclose(m1, m3)
    # The gusts really moved the vehicle.
    assert np.max(np.abs(s1[:, 0:3] - (0, 0, 2))) > 1e-4


def test_reset_reseeds_rng():
    d = Disturbances(gust_std=1.0, position_noise=0.01, seed=3)
    plant = Plant(PAPER, d)

    def positions():
        out = []
        for _ in range(20):
            plant.step(HOVER, 0.01)
            out.append(plant.measure().position)
        return out

    a = positions()
    plant.reset()
    b = positions()
    assert a == b
    assert a[0] != a[1]          # the noise is on


def test_motor_lag_delays_thrust():
    tau = 0.05
    lagged = Plant(PAPER.with_(motor_time_constant=tau))
    instant = Plant(PAPER)
    cmd = (MG + 5.0, 0.0, 0.0, 0.0)
    h0 = PAPER.hover_omega()
    w_cmd = math.sqrt((MG + 5.0) / (4 * PAPER.thrust_factor))
    lagged.step(cmd, 0.01)
    instant.step(cmd, 0.01)
    # First-order lag, exact over the 10 sub-steps: w = w_cmd + (w0 - w_cmd) exp(-t/tau).
    expected = w_cmd + (h0 - w_cmd) * math.exp(-0.01 / tau)
    assert lagged.omega == pytest.approx((expected,) * 4, rel=1e-12)
    assert lagged.applied[0] < instant.applied[0] == pytest.approx(MG + 5.0, rel=1e-12)
    assert lagged.s[5] < instant.s[5]
    for _ in range(99):                  # 1 s = 20 time constants
        lagged.step(cmd, 0.01)
    assert lagged.applied[0] == pytest.approx(MG + 5.0, rel=1e-8)


def test_constant_wind_accelerates_by_f_over_m():
    F = (0.9, -0.36, 0.18)
    plant = Plant(PAPER, Disturbances(wind_force=F))
    plant.reset(position=(0.0, 0.0, 5.0))
    T = 1.0
    run(plant, HOVER, T)
    a = np.array(F) / PAPER.mass
    np.testing.assert_allclose(plant.s[3:6], a * T, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(plant.s[0:3], np.array([0, 0, 5.0]) + 0.5 * a * T * T,
                               rtol=1e-9, atol=1e-12)
    assert plant.tilt() < 1e-9


def test_invalid_construction_rejected():
    with pytest.raises(ValueError):
        Plant(PAPER, max_substep=0.02)
    with pytest.raises(ValueError):
        Plant(PAPER, max_substep=0.0)
    with pytest.raises(ValueError):
        Plant(PAPER, Disturbances(gust_std=-1.0))
    with pytest.raises(ValueError):
        Plant(PAPER, Disturbances(wind_force=(float("nan"), 0.0, 0.0)))


def _tumble(h, duration=2.0):
    """Open loop: tilted, spinning at up to 5 rad/s, varying thrust and torques."""
    p = Plant(PAPER, max_substep=h)
    p.reset(position=(0.0, 0.0, 5.0), euler=(0.2, -0.1, 0.3), omega=(3.0, -2.0, 5.0))
    out = []
    for k in range(int(round(duration / 0.01))):
        p.step((20.0 + 3.0 * math.sin(0.05 * k), 0.05 * math.cos(0.1 * k), -0.03,
                0.01 * math.sin(0.07 * k)), 0.01)
        out.append(list(p.s))
    return np.array(out)


def test_default_substep_is_fourth_order_accurate_far_below_the_tracking_error():
    from quad_sim.plant import MAX_SUBSTEP
    ref = _tumble(MAX_SUBSTEP / 16)
    err = {h: np.abs(_tumble(h)[:, 0:3] - ref[:, 0:3]).max()
           for h in (MAX_SUBSTEP / 2, MAX_SUBSTEP)}
    assert err[MAX_SUBSTEP] < 1e-8                          # m, after 2 s of tumbling
    assert 10.0 < err[MAX_SUBSTEP] / err[MAX_SUBSTEP / 2] < 20.0     # h^4: 16


def test_motor_lag_bounds_the_substep_by_its_time_constant():
    lagged = PAPER.with_(motor_time_constant=0.005)
    p = Plant(lagged)
    seen = []
    import quad_sim.plant as plant_mod
    inner = plant_mod.rk4_steps

    def spy(s, h, n, *a):
        seen.append(h)
        return inner(s, h, n, *a)
    plant_mod.rk4_steps = spy
    try:
        p.reset(position=(0.0, 0.0, 5.0))
        p.step(HOVER, 0.01)
    finally:
        plant_mod.rk4_steps = inner
    assert max(seen) <= 0.005 / 20 + 1e-15 and len(seen) == 40

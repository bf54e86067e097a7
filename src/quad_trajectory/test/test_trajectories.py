"""quad_trajectory.trajectories: exact derivatives, the paper helix, parameter checking."""
import math

import numpy as np
import pytest

from quad_trajectory.trajectories import KINDS, make_trajectory

CASES = [
    ("paper_helix", {}),
    ("paper_helix", dict(radius=1.3, period=7.0, climb_rate=-0.2, center=[0.5, -1.0], z0=3.0,
                         yaw=0.4)),
    ("circle", {}),
    ("circle", dict(radius=0.7, period=3.0)),
    ("figure_eight", {}),
    ("figure_eight", dict(amplitude_x=1.5, amplitude_y=0.8, period=9.0, center=(1.0, 2.0))),
    ("hover", dict(position=(1.0, 2.0, 3.0), step_position=(2.0, 2.0, 4.0), step_time=50.0)),
]


@pytest.mark.parametrize("kind, params", CASES)
def test_derivatives_match_central_differences(kind, params):
    traj = make_trajectory(kind, **params)
    h = 1e-5
    for t in np.linspace(0.0, 40.0, 37) + 0.123:
        if kind == "hover" and abs(t - traj.step_time) < 1.0:
            continue
        r, rp, rm = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
        v_fd = (np.array(rp.position) - np.array(rm.position)) / (2 * h)
        a_fd = (np.array(rp.velocity) - np.array(rm.velocity)) / (2 * h)
        np.testing.assert_allclose(r.velocity, v_fd, atol=1e-7)
        np.testing.assert_allclose(r.acceleration, a_fd, atol=1e-7)
        assert r.yaw_rate == pytest.approx((rp.yaw - rm.yaw) / (2 * h), abs=1e-9)
        assert r.t == t
        assert r.is_finite()


def test_paper_helix_start_and_shape():
    traj = make_trajectory("paper_helix")
    r0 = traj.sample(0.0)
    assert r0.position == pytest.approx((2.0, 0.0, 2.0), abs=1e-15)
    w = 2 * math.pi / 20.0
    assert r0.velocity == pytest.approx((0.0, 2.0 * w, 0.05), abs=1e-15)
    assert r0.acceleration == pytest.approx((-2.0 * w * w, 0.0, 0.0), abs=1e-15)
    assert r0.yaw == 0.0
    # Quarter period: x = 0, y = 2; one period: back over the start, 1 m higher.
    assert traj.sample(5.0).position == pytest.approx((0.0, 2.0, 2.25), abs=1e-12)
    assert traj.sample(20.0).position == pytest.approx((2.0, 0.0, 3.0), abs=1e-12)
    for t in np.linspace(0, 30, 31):
        x, y, _ = traj.sample(t).position
        assert math.hypot(x, y) == pytest.approx(2.0, abs=1e-12)


def test_circle_is_level_and_hover_steps():
    c = make_trajectory("circle")
    assert c.sample(3.0).position[2] == c.sample(0.0).position[2] == 2.0
    hv = make_trajectory("hover", position=(0, 0, 1), step_position=(1, 2, 3), step_time=2.0)
    assert hv.sample(1.999).position == (0, 0, 1)
    assert hv.sample(2.0).position == (1, 2, 3)


def test_list_params_become_tuples():
    t = make_trajectory("circle", center=[1.0, 2.0])
    assert t.center == (1.0, 2.0)
    assert t.sample(0.0).position == pytest.approx((3.0, 2.0, 2.0))


def test_unknown_kind_rejected():
    with pytest.raises(ValueError, match="unknown trajectory"):
        make_trajectory("spiral")


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_unknown_param_rejected(kind):
    with pytest.raises(ValueError, match="no parameter"):
        make_trajectory(kind, speed=3.0)


@pytest.mark.parametrize("kind, name, value", [
    ("paper_helix", "radius", float("nan")),
    ("paper_helix", "climb_rate", float("inf")),
    ("paper_helix", "center", (0.0, float("nan"))),
    ("circle", "z0", -float("inf")),
    ("figure_eight", "amplitude_y", float("nan")),
    ("hover", "position", (0.0, float("inf"), 1.0)),
    ("hover", "step_time", float("nan")),
    ("paper_helix", "yaw", "north"),
])
def test_non_finite_param_rejected(kind, name, value):
    with pytest.raises(ValueError):
        make_trajectory(kind, **{name: value})


@pytest.mark.parametrize("kind", ["paper_helix", "circle", "figure_eight"])
@pytest.mark.parametrize("period", [0.0, -1.0])
def test_non_positive_period_rejected(kind, period):
    with pytest.raises(ValueError):
        make_trajectory(kind, period=period)

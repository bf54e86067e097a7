"""quad_sim.mixer: eq. (10) mixing, its inverse, the X frame and rotor-limit allocation."""
import math

import numpy as np
import pytest

from quad_core.contract import omega_d
from quad_sim.mixer import PLUS_ANGLES, Mixer
from quad_sim.vehicle import PAPER, REALISTIC, VehicleParams

B, L, D = PAPER.thrust_factor, PAPER.arm_length, PAPER.drag_factor
EPS = np.finfo(float).eps

# Rounding bounds, in units of EPS times the sum of |terms| a result is made of (each torque
# row of the mixer is a difference of terms ~1e5 rad^2/s^2 whose result may be ~1e-2 N m,
# so its rounding is relative to the terms, not to the result). A sum of n products is
# within gamma_n ~ n EPS of the exact one, relative to its |terms| (Higham, Accuracy and
# Stability of Numerical Algorithms, 3.1).
# The same 4-term row evaluated two ways (the mixer's left-to-right sum, eq. (10) grouped
# by hand): each within 4 + 1 (one more product) of the exact sum.
K_TWO_SUMS = 2 * (4 + 1)
# U -> W = M^-1 U (-> Omega = sqrt(W) -> Omega^2) -> M W: M^-1 from LAPACK (~n = 4, and it
# differs between BLAS builds), M^-1 U (4), sqrt then square (2), M W (4); 14, rounded up.
K_ROUND_TRIP = 16


def round_trip_scale(m, U, W=None):
    """Per row of M: the sum of |terms| the round trip U -> W -> M W is made of,
    |M| (|M^-1| |U|), plus |M| |W| for the W actually flown (shifted or scaled into the
    rotor range)."""
    w = np.abs(m.inverse) @ np.abs(np.asarray(U, dtype=float))
    if W is not None:
        w = w + np.abs(np.asarray(W, dtype=float))
    return np.abs(m.matrix) @ w


@pytest.fixture
def plus():
    return Mixer.from_params(PAPER)


def eq10(W, b=B, l=L, d=D):
    """Eq. (10), written out by hand."""
    W1, W2, W3, W4 = W
    return (b * (W1 + W2 + W3 + W4), l * b * (W4 - W2), l * b * (W3 - W1),
            d * (W2 + W4 - W1 - W3))


def test_plus_matrix_is_eq10_exactly(plus):
    lb = L * B
    expected = np.array([[B, B, B, B],
                         [0.0, -lb, 0.0, lb],
                         [-lb, 0.0, lb, 0.0],
                         [-D, D, -D, D]])
    assert np.array_equal(plus.matrix, expected)


@pytest.mark.parametrize("b, l, d", [(3.7634e-5, 0.225, 1.0), (1.2345678e-8, 0.0461234, 7.1e-11),
                                     (2.3e-6, 0.3172, 4.4e-8)])
def test_plus_matrix_matches_eq10_for_other_parameters(b, l, d):
    m = Mixer(b, d, l, 0.0, 1000.0, "plus")
    rng = np.random.default_rng(7)
    for _ in range(20):
        W = rng.uniform(0.0, 1e6, 4)
        got = m.wrench(tuple(W))
        exp = eq10(W, b, l, d)
        scale = np.abs(m.matrix) @ W
        for g, e, s in zip(got, exp, scale):
            assert abs(g - e) <= K_TWO_SUMS * EPS * s
    # The structural zeros are exact zeros.
    assert m.matrix[1, 0] == 0.0 and m.matrix[1, 2] == 0.0
    assert m.matrix[2, 1] == 0.0 and m.matrix[2, 3] == 0.0


def test_wrench_matches_eq10_on_random_speeds(plus):
    rng = np.random.default_rng(8)
    for _ in range(50):
        W = rng.uniform(0.0, 500.0 ** 2, 4)
        got, exp = plus.wrench(tuple(W)), eq10(W)
        scale = np.abs(plus.matrix) @ W
        for g, e, s in zip(got, exp, scale):
            assert abs(g - e) <= K_TWO_SUMS * EPS * s


@pytest.mark.parametrize("frame", ["plus", "x"])
def test_inverse_round_trip(frame):
    m = Mixer.from_params(PAPER.with_(frame=frame))
    # M M^-1 - I: each entry a 4-term sum (yaw row times a roll column: terms 6e4 that
    # cancel). LAPACK's inverse is accurate per column relative to the column's largest
    # entry (its structural zeros come out ~1e-12, not 0), so the scale of entry (r, c) is
    # sum_k |M_rk| times the largest |M^-1_kc|.
    residual = np.abs(m.matrix @ m.inverse - np.eye(4))
    scale = np.outer(np.abs(m.matrix).sum(axis=1), np.abs(m.inverse).max(axis=0))
    assert np.all(residual <= K_ROUND_TRIP * EPS * scale), residual / (EPS * scale)
    rng = np.random.default_rng(9)
    for _ in range(50):
        W = rng.uniform(0.0, 500.0 ** 2, 4)
        back = m.omega_sq_unclipped(m.wrench(tuple(W)))
        np.testing.assert_allclose(back, W, rtol=1e-9, atol=1e-6)
        U = (rng.uniform(0, 30), *rng.uniform(-1, 1, 2), rng.uniform(-0.1, 0.1))
        got = m.wrench(m.omega_sq_unclipped(U))
        # Yaw is a difference of ~1e5 rad^2/s^2 terms times d = 1: rounding ~1e-10 N m.
        err = np.abs(np.array(got) - U)
        assert np.all(err <= K_ROUND_TRIP * EPS * round_trip_scale(m, U)), err


def test_x_frame_rows():
    mx = Mixer.from_params(PAPER.with_(frame="x"))
    mp = Mixer.from_params(PAPER)
    k = L * B / math.sqrt(2.0)
    # Rotors at 45, -45, 225, 135 deg: roll = sum(y F), pitch = -sum(x F).
    np.testing.assert_allclose(mx.matrix[1], k * np.array([1, -1, -1, 1]), rtol=1e-12)
    np.testing.assert_allclose(mx.matrix[2], k * np.array([-1, -1, 1, 1]), rtol=1e-12)
    assert np.array_equal(mx.matrix[0], mp.matrix[0])
    assert np.array_equal(mx.matrix[3], mp.matrix[3])
    assert not np.allclose(mx.matrix[1], mp.matrix[1])
    assert not np.allclose(mx.matrix[2], mp.matrix[2])


def test_unknown_frame_rejected():
    with pytest.raises(ValueError):
        Mixer(B, D, L, 0.0, 500.0, "h")


@pytest.mark.parametrize("frame", ["plus", "x"])
def test_single_rotor_torque_is_r_cross_f(frame):
    m = Mixer.from_params(PAPER.with_(frame=frame))
    offset = 0.0 if frame == "plus" else 45.0
    W = 1.0e5
    for i, a_deg in enumerate(PLUS_ANGLES):
        a = math.radians(a_deg + offset)
        r = np.array([L * math.cos(a), L * math.sin(a), 0.0])
        F = np.array([0.0, 0.0, B * W])
        tau = np.cross(r, F)
        w = [0.0] * 4
        w[i] = W
        u = m.wrench(tuple(w))
        assert u[0] == pytest.approx(B * W, rel=1e-15)
        # abs: np.cross sees cos(90 deg) ~ 6e-17 where the mixer has an exact zero.
        assert u[1] == pytest.approx(tau[0], rel=1e-12, abs=1e-15)
        assert u[2] == pytest.approx(tau[1], rel=1e-12, abs=1e-15)


def test_rotor_at_plus_x_gives_negative_pitch(plus):
    u = plus.wrench((1.0e5, 0.0, 0.0, 0.0))
    assert u[2] < 0.0
    assert u[2] == pytest.approx(-L * B * 1.0e5, rel=1e-15)
    assert u[1] == 0.0


def test_omega_d_definition():
    assert omega_d((1.0, 2.0, 4.0, 8.0)) == 8.0 + 2.0 - 4.0 - 1.0


# -- allocation with limits ------------------------------------------------------------------
def test_allocate_in_range_reproduces_command(plus):
    rng = np.random.default_rng(10)
    for _ in range(100):
        U = (rng.uniform(10.0, 25.0), *rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.02, 0.02))
        omega, sat = plus.allocate(U)
        assert not sat
        got = plus.wrench(tuple(o * o for o in omega))
        err = np.abs(np.array(got) - U)
        assert np.all(err <= K_ROUND_TRIP * EPS * round_trip_scale(plus, U)), err


@pytest.mark.parametrize("U1", [60.0, 40.0, 0.0, -5.0])
def test_allocate_thrust_only_saturation_keeps_torques(plus, U1):
    U = (U1, 0.4, -0.3, 0.05)
    omega, sat = plus.allocate(U)
    assert sat
    assert all(PAPER.omega_min <= o <= PAPER.omega_max for o in omega)
    W = [o * o for o in omega]
    got = plus.wrench(tuple(W))
    # The torques survive the common shift of every W_i (one more rounding each, covered
    # by adding the W flown to the scale).
    err = np.abs(np.array(got[1:]) - U[1:])
    assert np.all(err <= K_ROUND_TRIP * EPS * round_trip_scale(plus, U, W)[1:]), err
    # Only thrust changed, and it was moved to the nearest reachable value.
    assert got[0] != pytest.approx(U1)
    if U1 > 30.0:
        assert got[0] < U1 and max(omega) == pytest.approx(PAPER.omega_max, rel=1e-12)
    else:
        assert got[0] > U1 and min(omega) == pytest.approx(PAPER.omega_min, abs=1e-9)


def test_allocate_huge_torque_scales_torques_and_stays_in_range(plus):
    rng = np.random.default_rng(11)
    for _ in range(100):
        U = (rng.uniform(-50, 80), *rng.uniform(-100, 100, 3))
        omega, sat = plus.allocate(U)
        assert sat
        assert all(PAPER.omega_min <= o <= PAPER.omega_max for o in omega)
        W = [o * o for o in omega]
        got = plus.wrench(tuple(W))
        # Torques are scaled down around the mean: same direction, smaller size. The
        # unclipped W (~1e7 rad^2/s^2 for 100 N m) are what the scaling rounds.
        t_req, t_got = np.array(U[1:]), np.array(got[1:])
        alpha = (t_got @ t_req) / (t_req @ t_req)
        assert 0.0 < alpha < 1.0
        err = np.abs(t_got - alpha * t_req)
        tol = K_ROUND_TRIP * EPS * round_trip_scale(plus, U, W)[1:]
        # alpha is fitted to t_got: the rounding of one component (yaw's, a difference of
        # terms ~1e6 with d = 1: ~1e-9 N m) moves alpha by up to |rounding| / |t_req|, and
        # so every component of alpha t_req by up to |rounding|.
        assert np.all(err <= tol + np.linalg.norm(tol)), (err, tol)


def test_allocate_with_nonzero_omega_min():
    p = PAPER.with_(omega_min=100.0)
    m = Mixer.from_params(p)
    omega, sat = m.allocate((0.0, 0.0, 0.0, 0.0))
    assert sat
    assert omega == pytest.approx((100.0,) * 4, rel=1e-12)


def test_hover_omega_paper():
    h = PAPER.hover_omega()
    assert h == pytest.approx(342.0, abs=1.0)
    assert 4 * PAPER.thrust_factor * h * h == pytest.approx(PAPER.mass * PAPER.gravity,
                                                            rel=1e-14)
    omega, sat = Mixer.from_params(PAPER).allocate((PAPER.mass * PAPER.gravity, 0, 0, 0))
    assert not sat
    assert omega == pytest.approx((h,) * 4, rel=1e-12)
    assert REALISTIC.hover_omega() == h


def test_vehicle_validate_rejects_bad_params():
    PAPER.validate()
    for bad in (dict(mass=0.0), dict(ixx=float("nan")), dict(omega_min=600.0),
                dict(frame="h"), dict(omega_max=300.0), dict(linear_drag=-1.0)):
        with pytest.raises(ValueError):
            VehicleParams(**bad).validate()

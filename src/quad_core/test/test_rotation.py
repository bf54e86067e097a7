"""quad_core.rotation: angle wrapping, Euler/quaternion/matrix conversions, rate kinematics."""
import itertools
import math

import numpy as np
import pytest
from scipy.linalg import expm

from scipy.spatial.transform import Rotation


# Independent oracles: scipy's rotations (intrinsic Z-Y-X = R = Rz(psi) Ry(theta) Rx(phi)).
def rot_zyx(phi, theta, psi):
    return Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()


def euler_from_matrix(R):
    psi, theta, phi = Rotation.from_matrix(R).as_euler("ZYX")
    return phi, theta, psi


def skew(w):
    """[w]x: skew(w) @ v == cross(w, v)."""
    return np.cross(np.asarray(w, dtype=float), np.eye(3)).T
from quad_core import rotation as rot

PI = math.pi
EPS = np.finfo(float).eps


# -- wrap_angle ----------------------------------------------------------------------------
@pytest.mark.parametrize("a, expected", [
    (0.0, 0.0), (PI, PI), (-PI, PI), (3 * PI, PI), (-3 * PI, PI),
    (PI / 2, PI / 2), (-PI / 2, -PI / 2), (2 * PI + 0.5, 0.5), (-2 * PI - 0.5, -0.5),
])
def test_wrap_angle_known_values(a, expected):
    assert rot.wrap_angle(a) == pytest.approx(expected, abs=1e-12)


def test_wrap_angle_pi_edges_are_exact():
    # (-pi, pi]: +pi stays, -pi maps to +pi, never to -pi.
    assert rot.wrap_angle(PI) == PI
    assert rot.wrap_angle(-PI) == PI
    # One ulp either side of +-pi: still inside (-pi, pi] and the same angle mod 2 pi.
    for a in (math.nextafter(PI, 4.0), math.nextafter(PI, 0.0),
              math.nextafter(-PI, -4.0), math.nextafter(-PI, 0.0)):
        w = rot.wrap_angle(a)
        assert -PI < w <= PI
        assert abs(math.remainder(a - w, 2 * PI)) < 1e-12
    assert rot.wrap_angle(math.nextafter(-PI, 0.0)) == pytest.approx(-PI, abs=1e-12)
    assert rot.wrap_angle(math.nextafter(-PI, 0.0)) > -PI


def test_wrap_angle_random_range_and_equivalence():
    rng = np.random.default_rng(1)
    for a in np.concatenate([rng.uniform(-50, 50, 500), rng.uniform(-1e4, 1e4, 100)]):
        w = rot.wrap_angle(float(a))
        assert -PI < w <= PI
        k = (a - w) / (2 * PI)
        assert abs(k - round(k)) < 1e-9
        assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
        assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)


# -- Euler <-> quaternion <-> matrix ---------------------------------------------------------
GRID = list(itertools.product(np.linspace(-3.0, 3.0, 7), np.linspace(-1.5, 1.5, 7),
                              np.linspace(-3.0, 3.0, 7)))


def test_euler_quat_round_trip_grid():
    for phi, theta, psi in GRID:
        q = rot.euler_to_quat(phi, theta, psi)
        assert math.fsum(c * c for c in q) == pytest.approx(1.0, abs=1e-14)
        back = rot.quat_to_euler(*q)
        assert back == pytest.approx((phi, theta, psi), abs=1e-9)


def test_quat_euler_quat_round_trip_random_quaternions():
    rng = np.random.default_rng(2)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q2 = np.array(rot.euler_to_quat(*rot.quat_to_euler(*q)))
        # q and -q are the same rotation.
        assert min(np.abs(q - q2).max(), np.abs(q + q2).max()) < 1e-8


def test_quat_to_matrix_equals_rotation_matrix():
    for phi, theta, psi in GRID:
        R1 = np.array(rot.rotation_matrix(phi, theta, psi))
        R2 = np.array(rot.quat_to_matrix(*rot.euler_to_quat(phi, theta, psi)))
        np.testing.assert_allclose(R2, R1, atol=1e-14)


def test_rotation_matrix_orthonormal_and_equals_rz_ry_rx():
    rng = np.random.default_rng(3)
    angles = [tuple(a) for a in rng.uniform([-PI, -PI / 2, -PI], [PI, PI / 2, PI], (200, 3))]
    for phi, theta, psi in GRID + angles:
        R = np.array(rot.rotation_matrix(phi, theta, psi))
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        # Two ways to the same matrix: products of three sines/cosines (<= 1 ulp each from
        # libm) summed in pairs here; scipy's half-angle quaternions, composed twice (4-term
        # sums) and turned into a matrix. Each within ~15 eps of the exact entry (<= 1).
        np.testing.assert_allclose(R, rot_zyx(phi, theta, psi), rtol=0, atol=32 * EPS)


def test_rotation_matrix_known_axes():
    # Pure yaw of +90 deg turns body x to world y; pure pitch +90 deg turns body z to world x;
    # pure roll +90 deg turns body z to world -y.
    R = np.array(rot.rotation_matrix(0.0, 0.0, PI / 2))
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    R = np.array(rot.rotation_matrix(0.0, PI / 2, 0.0))
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    R = np.array(rot.rotation_matrix(PI / 2, 0.0, 0.0))
    np.testing.assert_allclose(R @ [0, 0, 1], [0, -1, 0], atol=1e-15)


# -- rate kinematics ------------------------------------------------------------------------
def test_body_and_euler_rates_are_inverse():
    rng = np.random.default_rng(4)
    for _ in range(300):
        phi, psi = rng.uniform(-PI, PI, 2)
        theta = rng.uniform(-1.4, 1.4)
        w = rng.uniform(-5, 5, 3)
        e = rot.body_rates_to_euler_rates(phi, theta, *w)
        back = rot.euler_rates_to_body_rates(phi, theta, *e)
        np.testing.assert_allclose(back, w, atol=1e-10)
        e2 = rot.body_rates_to_euler_rates(phi, theta,
                                           *rot.euler_rates_to_body_rates(phi, theta, *w))
        np.testing.assert_allclose(e2, w, atol=1e-10)


def test_euler_rates_match_finite_difference_of_rotating_body():
    # A body rotating with constant body rate w: R(t) = R0 expm(t [w]x), so R_dot = R [w]x.
    # The Euler angles of R(t) differentiated numerically must equal T(phi, theta) w.
    rng = np.random.default_rng(5)
    h = 1e-5
    for _ in range(50):
        phi0, psi0 = rng.uniform(-2.5, 2.5, 2)
        theta0 = rng.uniform(-1.2, 1.2)
        w = rng.uniform(-3, 3, 3)
        R0 = rot_zyx(phi0, theta0, psi0)
        ep = np.array(euler_from_matrix(R0 @ expm(h * skew(w))))
        em = np.array(euler_from_matrix(R0 @ expm(-h * skew(w))))
        d = ep - em
        d = np.array([rot.wrap_angle(x) for x in d]) / (2 * h)
        expected = rot.body_rates_to_euler_rates(phi0, theta0, *w)
        np.testing.assert_allclose(expected, d, atol=1e-7)


def test_rotation_matrix_derivative_is_R_times_skew_body_rate():
    # Differentiate R(phi, theta, psi) along Euler rates T w: must give R [w]x.
    rng = np.random.default_rng(6)
    h = 1e-6
    for _ in range(50):
        e0 = np.array([rng.uniform(-2, 2), rng.uniform(-1.2, 1.2), rng.uniform(-2, 2)])
        w = rng.uniform(-3, 3, 3)
        de = np.array(rot.body_rates_to_euler_rates(e0[0], e0[1], *w))
        Rp = np.array(rot.rotation_matrix(*(e0 + h * de)))
        Rm = np.array(rot.rotation_matrix(*(e0 - h * de)))
        Rdot = (Rp - Rm) / (2 * h)
        np.testing.assert_allclose(Rdot, np.array(rot.rotation_matrix(*e0)) @ skew(w),
                                   atol=1e-7)

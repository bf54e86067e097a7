"""quad_se3.geometric against independent oracles: scipy's rotations, a rigid body
integrated here with scipy (not the plant's dynamics), the paper's definitions."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from quad_core.types import Reference, VehicleState
from quad_core.so3 import euler_zyx, hat, matrix_zyx, vee
from quad_se3.geometric import SE3AttitudeController, SE3PositionController, attitude_error

RNG = np.random.default_rng(13)
M, G = 1.8, 9.81
EPS = np.finfo(float).eps


def random_R():
    return Rotation.random(random_state=RNG).as_matrix()


def test_hat_and_vee_are_the_cross_product_and_its_inverse():
    for _ in range(50):
        a, b = RNG.normal(size=3), RNG.normal(size=3)
        # Each component is a difference of two products, rounded in its own order by each
        # side: np.cross within gamma_2, the BLAS product (3 terms, one zero) within
        # gamma_3, of the sum of |terms| |a_j b_k| + |a_k b_j|.
        terms = np.abs(hat(a)) @ np.abs(b)
        assert np.all(np.abs(hat(a) @ b - np.cross(a, b)) <= (2 + 3) * EPS * terms)
        np.testing.assert_allclose(vee(hat(a)), a, atol=1e-14)


def test_zyx_angles_are_scipys():
    for _ in range(50):
        phi, theta, psi = RNG.uniform(-1.4, 1.4, 3)
        R = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
        np.testing.assert_allclose(matrix_zyx(phi, theta, psi), R, atol=1e-14)
        np.testing.assert_allclose(euler_zyx(R), (phi, theta, psi), atol=1e-12)


def test_attitude_error_properties():
    for _ in range(200):
        R, Rd = random_R(), random_R()
        e, psi = attitude_error(R, Rd)
        e_back, psi_back = attitude_error(Rd, R)
        np.testing.assert_allclose(e_back, -e, atol=1e-14)      # antisymmetric
        assert psi == pytest.approx(psi_back, abs=1e-14) and 0.0 <= psi <= 2.0 + 1e-14
        assert e @ e == pytest.approx(psi * (2.0 - psi), abs=1e-12)   # Lee et al., eq. (24)
        np.testing.assert_allclose(attitude_error(R, R)[0], 0.0, atol=1e-14)
    # R = R_d exp(theta n^): e_R = sin(theta) n, Psi = 1 - cos(theta).
    for _ in range(100):
        n = RNG.normal(size=3)
        n /= np.linalg.norm(n)
        theta = RNG.uniform(0.0, math.pi)
        Rd = random_R()
        R = Rd @ Rotation.from_rotvec(theta * n).as_matrix()
        e, psi = attitude_error(R, Rd)
        np.testing.assert_allclose(e, math.sin(theta) * n, atol=1e-12)
        assert psi == pytest.approx(1.0 - math.cos(theta), abs=1e-12)


def hover_state(p=(0.0, 0.0, 2.0), v=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0)):
    return VehicleState(0.0, p, v, quat)


def test_position_loop_at_the_reference_asks_for_the_weight_along_b3():
    ctrl = SE3PositionController(M, G)
    for yaw in (0.0, 0.7, -2.0):
        cmd = ctrl.update(hover_state(), Reference(1.0, (0.0, 0.0, 2.0), yaw=yaw))
        assert cmd.thrust == pytest.approx(M * G, rel=1e-12) and cmd.saturated == ()
        assert (cmd.roll, cmd.pitch) == pytest.approx((0.0, 0.0), abs=1e-12)
        assert cmd.yaw == pytest.approx(yaw, abs=1e-12)


def test_desired_attitude_points_b3_along_the_force_with_the_commanded_heading():
    ctrl = SE3PositionController(M, G, max_tilt=math.radians(80.0), max_thrust=1e3)
    for _ in range(200):
        st = hover_state(p=tuple(RNG.uniform(-1, 1, 3)), v=tuple(RNG.uniform(-1, 1, 3)))
        ref = Reference(0.0, (0.0, 0.0, 2.0), (0.0, 0.0, 0.0), tuple(RNG.uniform(-2, 2, 3)),
                        float(RNG.uniform(-3, 3)))
        F, sat = ctrl.desired_force(st, ref)
        cmd = ctrl.update(st, ref)
        Rd = matrix_zyx(cmd.roll, cmd.pitch, cmd.yaw)
        np.testing.assert_allclose(Rd[:, 2], F / np.linalg.norm(F), atol=1e-12)
        # b1d is the projection of (cos psi_d, sin psi_d, 0) on the plane normal to b3d.
        b1c = np.array([math.cos(ref.yaw), math.sin(ref.yaw), 0.0])
        proj = b1c - (b1c @ Rd[:, 2]) * Rd[:, 2]
        np.testing.assert_allclose(Rd[:, 0], proj / np.linalg.norm(proj), atol=1e-12)
        if not sat:
            expect = M * (-6.0 * (np.array(st.position) - (0, 0, 2)) * [1, 1, 8 / 6]
                          - np.array(st.velocity) * [4.0, 4.0, 5.0]
                          + np.array(ref.acceleration)) + M * G * np.array([0, 0, 1])
            np.testing.assert_allclose(F, expect, atol=1e-12)


def test_position_loop_limits_tilt_and_thrust():
    ctrl = SE3PositionController(M, G)
    cmd = ctrl.update(hover_state(), Reference(0.0, (50.0, 0.0, 2.0)))
    assert "tilt" in cmd.saturated
    assert math.acos(math.cos(cmd.roll) * math.cos(cmd.pitch)) == pytest.approx(
        math.radians(35.0), abs=1e-9)
    assert cmd.thrust <= 33.9 + 1e-9
    with pytest.raises(ValueError):
        SE3PositionController(M, G, max_thrust=10.0)


def rigid_body(ctrl, R0, W0, Rd_of_t, T=4.0, dt=0.01, J=(0.022, 0.022, 0.0439)):
    """Euler's equations and R_dot = R hat(W), integrated by scipy between control steps
    (torque held), the controller called every dt; returns the final (R, W)."""
    Jm = np.diag(J)
    R, W = R0, np.asarray(W0, dtype=float)
    for k in range(int(round(T / dt))):
        t = k * dt
        u = ctrl.update(t, R, W, Rd_of_t(t))

        def f(_, x):
            Rm, w = x[:9].reshape(3, 3), x[9:]
            return np.concatenate(((Rm @ hat(w)).ravel(),
                                   np.linalg.solve(Jm, u - np.cross(w, Jm @ w))))
        x = solve_ivp(f, (0.0, dt), np.concatenate((R.ravel(), W)), rtol=1e-10,
                      atol=1e-12).y[:, -1]
        U, _, Vt = np.linalg.svd(x[:9].reshape(3, 3))          # back onto SO(3)
        R, W = U @ Vt, x[9:]
    return R, W


@pytest.mark.parametrize("angle_deg", [30.0, 120.0, 170.0])
def test_attitude_loop_brings_a_large_error_to_zero(angle_deg):
    ctrl = SE3AttitudeController(torque_max=(10.0, 10.0, 10.0))
    Rd = random_R()
    n = RNG.normal(size=3)
    R0 = Rd @ Rotation.from_rotvec(math.radians(angle_deg) * n / np.linalg.norm(n)).as_matrix()
    R, W = rigid_body(ctrl, R0, (0.5, -0.3, 0.2), lambda t: Rd, T=6.0)
    assert attitude_error(R, Rd)[1] < 1e-6 and np.linalg.norm(W) < 1e-3


def test_attitude_loop_tracks_a_turning_setpoint_with_its_rate_feedforward():
    rate = 0.8                                          # rad/s about world z

    def Rd_of_t(t):
        return Rotation.from_rotvec([0.0, 0.0, rate * t]).as_matrix() @ matrix_zyx(0.2, 0.0, 0.0)
    errs = {}
    for ff in (True, False):
        ctrl = SE3AttitudeController(feedforward=ff)
        R, _ = rigid_body(ctrl, Rd_of_t(0.0), (0.0, 0.0, 0.0), Rd_of_t, T=5.0)
        errs[ff] = math.degrees(math.acos(1.0 - attitude_error(R, Rd_of_t(5.0 - 0.01))[1]))
    assert errs[True] < 2.0 and errs[True] < 0.5 * errs[False], errs


@pytest.mark.parametrize("bad", [dict(inertia=(0.0, 1.0, 1.0)), dict(torque_max=(1.0, 1.0))])
def test_bad_attitude_settings_are_refused(bad):
    with pytest.raises(ValueError):
        SE3AttitudeController(**bad)


def test_the_attitude_feed_forward_is_bounded_and_a_smooth_setpoint_is_untouched():
    """A setpoint that jumps (a tilt limit engaging) is fed forward at most at the bounds;
    a smooth one (a slow roll) gives the same rates, bit for bit, as the unbounded law."""
    from quad_se3.geometric import FF_MAX_ACCEL, FF_MAX_RATE, SE3AttitudeController
    from quad_core.so3 import matrix_zyx
    law = SE3AttitudeController()
    free = SE3AttitudeController(feedforward_max_rate=1e9, feedforward_max_accel=1e12)
    law.desired_rates(0.0, matrix_zyx(0.0, 0.0, 0.0))
    Wd, dWd = law.desired_rates(0.01, matrix_zyx(0.6, 0.0, 0.0))    # 0.6 rad in one step
    assert abs(Wd[0]) == FF_MAX_RATE and abs(dWd[0]) == FF_MAX_ACCEL
    for c in (law, free):
        c.reset()
    for k in range(50):
        Rd = matrix_zyx(0.001 * k * k * 0.01, 0.0, 0.0)
        a, b = law.desired_rates(k * 0.01, Rd), free.desired_rates(k * 0.01, Rd)
        assert all(np.array_equal(x, y) for x, y in zip(a, b))
    with pytest.raises(ValueError, match="positive"):
        SE3AttitudeController(feedforward_max_rate=0.0)

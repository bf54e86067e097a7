"""quad_backstepping.backstepping: Lyapunov property, exact attitude inversion, limits, gains."""
import math

import numpy as np
import pytest

from quad_backstepping.backstepping import (PAPER_GAINS, BacksteppingController,
                                            BacksteppingLimits, axis_accel, validate_gains)
from quad_core.types import Reference, VehicleState
from scipy.spatial.transform import Rotation

M, G = 1.8, 9.81          # kg, m/s^2: the study's Table 1


@pytest.fixture
def ctrl():
    return BacksteppingController(M, G, PAPER_GAINS)


def thrust_accel(cmd):
    """R(phi, theta, psi) e_z U1 / m, R = Rz(psi) Ry(theta) Rx(phi) by scipy (independent)."""
    R = Rotation.from_euler("ZYX", [cmd.yaw, cmd.pitch, cmd.roll]).as_matrix()
    return R[:, 2] * cmd.thrust / M


def law(ka, kb, r, rd, rdd, p, v):
    """The backstepping acceleration derived by hand: with e1 = r - p, e2 = v - rd - ka e1
    and V = (e1^2 + e2^2) / 2, a = rdd + (1 - ka^2) e1 - (ka + kb) e2 gives
    dV/dt = -ka e1^2 - kb e2^2."""
    e1 = r - p
    e2 = v - rd - ka * e1
    return rdd + (1.0 - ka * ka) * e1 - (ka + kb) * e2


def test_lyapunov_derivative_is_negative_definite():
    rng = np.random.default_rng(30)
    for _ in range(500):
        ka, kb = rng.uniform(0.1, 20.0, 2)
        r, rd, rdd, p, v = rng.uniform(-10, 10, 5)
        a, e1, e2 = axis_accel(ka, kb, r, rd, rdd, p, v)
        assert a == pytest.approx(law(ka, kb, r, rd, rdd, p, v), rel=1e-12, abs=1e-9)
        assert e1 == r - p
        assert e2 == pytest.approx(v - rd - ka * e1, abs=1e-12)
        de1 = rd - v                       # d/dt (r - p)
        de2 = a - rdd - ka * de1           # d/dt (v - r_dot - ka e1) with p_ddot = a
        vdot = e1 * de1 + e2 * de2
        expected = -ka * e1 ** 2 - kb * e2 ** 2
        assert vdot == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert vdot <= 1e-9


def test_attitude_inversion_is_exact_within_limits(ctrl):
    rng = np.random.default_rng(31)
    for _ in range(300):
        ax, ay = rng.uniform(-3, 3, 2)
        az = rng.uniform(-4, 4)
        yaw = rng.uniform(-math.pi, math.pi)
        cmd = ctrl.attitude_from_accel(ax, ay, az, yaw, t=1.5)
        assert cmd.saturated == ()
        assert cmd.yaw == yaw and cmd.t == 1.5
        np.testing.assert_allclose(thrust_accel(cmd), (ax, ay, az + G), rtol=1e-12,
                                   atol=1e-12)


def test_update_uses_the_axis_gains(ctrl):
    st = VehicleState(position=(0.01, -0.02, 1.99), velocity=(0.005, 0.0, -0.01))
    ref = Reference(t=2.0, position=(0.0, 0.0, 2.0), velocity=(0.0, 0.01, 0.0),
                    acceleration=(0.2, 0.0, 0.1), yaw=0.3)
    cmd = ctrl.update(st, ref)
    k1, k2, k3, k4, k5, k6 = PAPER_GAINS
    ax = law(k3, k4, 0.0, 0.0, 0.2, 0.01, 0.005)
    ay = law(k5, k6, 0.0, 0.01, 0.0, -0.02, 0.0)
    az = law(k1, k2, 2.0, 0.0, 0.1, 1.99, -0.01)
    assert cmd.t == 2.0 and cmd.saturated == ()
    np.testing.assert_allclose(thrust_accel(cmd), (ax, ay, az + G), rtol=1e-12, atol=1e-12)


def tilt_of(cmd):
    return math.acos(math.cos(cmd.roll) * math.cos(cmd.pitch))


def test_tilt_limit(ctrl):
    lim = ctrl.limits
    rng = np.random.default_rng(32)
    for _ in range(200):
        ang = rng.uniform(-math.pi, math.pi)
        mag = rng.uniform(8.0, 100.0)
        ax, ay = mag * math.cos(ang), mag * math.sin(ang)
        yaw = rng.uniform(-math.pi, math.pi)
        cmd = ctrl.attitude_from_accel(ax, ay, 0.0, yaw)
        assert "tilt" in cmd.saturated and "thrust" not in cmd.saturated
        assert tilt_of(cmd) <= lim.max_tilt + 1e-9
        assert tilt_of(cmd) == pytest.approx(lim.max_tilt, abs=1e-9)
        A = thrust_accel(cmd)
        # Altitude keeps priority; the horizontal direction is kept.
        assert A[2] == pytest.approx(G, rel=1e-12)
        assert math.atan2(A[1], A[0]) == pytest.approx(ang, abs=1e-9)
        assert cmd.thrust <= lim.max_thrust + 1e-9


def test_thrust_limit_horizontal_scaled(ctrl):
    lim = ctrl.limits
    cmd = ctrl.attitude_from_accel(10.0, -2.0, 8.0, 0.4)
    assert "thrust" in cmd.saturated and "tilt" not in cmd.saturated
    assert cmd.thrust <= lim.max_thrust + 1e-9
    assert cmd.thrust == pytest.approx(lim.max_thrust, rel=1e-12)
    A = thrust_accel(cmd)
    assert A[2] == pytest.approx(8.0 + G, rel=1e-12)
    assert A[1] / A[0] == pytest.approx(-2.0 / 10.0, rel=1e-9)
    assert tilt_of(cmd) <= lim.max_tilt + 1e-9


def test_thrust_limit_vertical_alone(ctrl):
    lim = ctrl.limits
    for ax in (0.0, 3.0):
        cmd = ctrl.attitude_from_accel(ax, 0.0, 30.0, 0.0)
        assert "thrust" in cmd.saturated
        assert cmd.thrust == pytest.approx(lim.max_thrust, rel=1e-12)
        assert cmd.roll == 0.0 and cmd.pitch == 0.0


def test_descent_limit(ctrl):
    lim = ctrl.limits
    cmd = ctrl.attitude_from_accel(0.5, 0.2, -30.0, 0.0)
    assert "descent" in cmd.saturated
    A = thrust_accel(cmd)
    assert A[2] == pytest.approx(lim.min_vertical_accel, rel=1e-12)
    assert cmd.thrust > 0.0
    assert tilt_of(cmd) <= lim.max_tilt + 1e-9
    # Descent just above the limit is not saturated.
    cmd = ctrl.attitude_from_accel(0.0, 0.0, -G + 0.6, 0.0)
    assert cmd.saturated == ()


@pytest.mark.parametrize("bad", [
    (0, 1, 1, 1, 1, 1), (1, 1, -2.0, 1, 1, 1), (1, 1, 1, float("nan"), 1, 1),
    (1, 1, 1, 1, float("inf"), 1), (1,) * 5, (1,) * 7, ("1", 1, 1, 1, 1, 1),
    (1, 1, 1, 1, 1, None),
])
def test_validate_gains_rejects(bad):
    with pytest.raises(ValueError):
        validate_gains(bad)
    with pytest.raises(ValueError):
        BacksteppingController(M, G, bad)


def test_validate_gains_accepts_and_converts():
    g = validate_gains([1, 2, 3, 4, 5, 6.5])
    assert g == (1.0, 2.0, 3.0, 4.0, 5.0, 6.5)
    assert all(type(k) is float for k in g)


def test_limits_validation():
    for bad in (dict(max_tilt=0.0), dict(max_tilt=math.pi / 2), dict(max_thrust=-1.0),
                dict(min_vertical_accel=0.0), dict(max_thrust=float("nan"))):
        with pytest.raises(ValueError):
            BacksteppingController(M, G, limits=BacksteppingLimits(**bad))


@pytest.mark.parametrize("bad, says", [
    (dict(max_thrust=M * G), "must exceed the weight"),                 # cannot hover
    (dict(max_thrust=30.0, min_vertical_accel=20.0), "out of order"),   # band inverted
    (dict(min_vertical_accel=G), "below gravity"),                      # cannot descend
])
def test_limits_out_of_order_are_refused_with_the_reason(bad, says):
    with pytest.raises(ValueError, match=says):
        BacksteppingController(M, G, limits=BacksteppingLimits(**bad))


def test_closed_loop_point_mass_converges(ctrl):
    """p_ddot = R e_z U1/m - g e_z with the commanded attitude applied instantly."""
    dt = 0.001
    p = np.array([0.0, 0.0, -1.0])
    v = np.zeros(3)
    ref = Reference(position=(2.0, 0.0, 2.0), yaw=0.0)
    errs = []
    for k in range(int(round(10.0 / dt))):
        cmd = ctrl.update(VehicleState(k * dt, tuple(p), tuple(v)), ref)
        assert tilt_of(cmd) <= ctrl.limits.max_tilt + 1e-9
        assert cmd.thrust <= ctrl.limits.max_thrust + 1e-9
        a = thrust_accel(cmd) - (0.0, 0.0, G)
        p = p + v * dt + 0.5 * a * dt * dt      # exact for the held acceleration
        v = v + a * dt
        errs.append(np.abs(p - ref.position).max())
    assert errs[-1] < 1e-3
    assert np.max(np.abs(v)) < 1e-3
    # It went there monotonically enough: no large overshoot beyond the start error.
    assert max(errs) <= 3.0 + 1e-9

"""The SE(3) position loop's offset-free option (quad_core.disturbance's observer; the
derivation: docs/se3.md), without ROS: on a point mass whose attitude follows R_d exactly
(so the position loop is all there is), a constant force and a wrong model mass leave
the offset of Lee et al.'s law, computed here from its rest point, with the option off,
and none with it on; the bound, the bleed at a limit, reset and the refusals."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quad_core.disturbance import BANDWIDTH_RANGE, MAX_ACCEL_RANGE, DisturbanceObserver
from quad_core.params import declared
from quad_core.so3 import matrix_zyx
from quad_core.types import Reference, VehicleState
from quad_se3.geometric import SE3PositionController
from quad_se3.loops import POSITION, SE3PositionParams

M, G = 1.8, 9.81
KX = np.array([6.0, 6.0, 8.0])          # SE3PositionGains' defaults
TARGET = np.array([0.5, -0.3, 2.0])


def quat_of(R):
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return (w, x, y, z)


def point_mass(ctrl, T=20.0, dt=0.01, mass=M, force=(0.0, 0.0, 0.0), target=TARGET,
               hook=None):
    """m_t p_ddot = U1 b3 - m_t g e3 + force, with b3 = R_d e3 of the last command (an
    ideal attitude loop) and U1 held over each step (exact for a held force); returns the
    final position error p - p_d."""
    p, v = np.array([0.0, 0.0, 2.0]), np.zeros(3)
    quat = (1.0, 0.0, 0.0, 0.0)
    ctrl.reset()
    for k in range(int(round(T / dt))):
        cmd = ctrl.update(VehicleState(k * dt, tuple(p), tuple(v), quat),
                          Reference(k * dt, tuple(target)))
        Rd = matrix_zyx(cmd.roll, cmd.pitch, cmd.yaw)
        quat = quat_of(Rd)          # the attitude the next step measures
        a = cmd.thrust * Rd[:, 2] / mass - G * np.array([0.0, 0.0, 1.0]) \
            + np.asarray(force) / mass
        p, v = p + v * dt + 0.5 * a * dt * dt, v + a * dt
        if hook:
            hook(k, ctrl, cmd)
    return p - target


def plain_offset(mass, force):
    """The rest point of F = m (-kx e_x + g e3) = m_t g e3 - force (Lee et al.'s law)."""
    return (np.asarray(force) - (mass - M) * G * np.array([0.0, 0.0, 1.0])) / (M * KX)


@pytest.mark.parametrize("mass, force", [(M, (1.0, 0.5, 0.0)), (M, (0.0, 0.0, 2.0)),
                                         (1.2 * M, (0.0, 0.0, 0.0)),
                                         (0.8 * M, (0.0, 0.0, 0.0)),
                                         (1.2 * M, (1.0, 0.5, 0.0))])
def test_a_constant_force_and_a_mass_error_leave_no_steady_error(mass, force):
    off = point_mass(SE3PositionController(M, G, disturbance_observer=False), mass=mass,
                     force=force)
    np.testing.assert_allclose(off, plain_offset(mass, force), atol=1e-6)
    assert np.abs(off).max() > 0.05          # the plain law's offset is real here
    on = point_mass(SE3PositionController(M, G), mass=mass, force=force)
    assert np.abs(on).max() < 1e-6, on


def test_the_estimate_is_bounded_and_leaves_the_rest_of_the_offset():
    """d = 1/1.8 m/s^2 in x against a bound of 0.3: d_hat stops at 0.3, and the plain law's
    offset is left for the rest, (force - m 0.3)/(m kx)."""
    seen = []
    ctrl = SE3PositionController(M, G, observer_max_accel=0.3)
    e = point_mass(ctrl, force=(1.0, 0.0, 0.0), hook=lambda k, c, cmd: seen.append(c.d_hat))
    assert np.abs(seen).max() <= 0.3
    assert ctrl.d_hat[0] == 0.3
    assert e[0] == pytest.approx((1.0 - M * 0.3) / (M * KX[0]), abs=1e-6)


def test_at_a_limit_the_estimate_does_not_grow():
    """50 m away the tilt limit holds every step: the residuals are not used, so the
    estimate of a 1 N wind stays 0 (it bleeds towards 0 from 0)."""
    seen = []
    point_mass(SE3PositionController(M, G), T=1.0, force=(1.0, 0.0, 0.0),
               target=(50.0, 0.0, 2.0), hook=lambda k, c, cmd: seen.append(
                   (c.d_hat, cmd.saturated)))
    assert all("tilt" in sat for _, sat in seen)
    assert all(d == (0.0, 0.0, 0.0) for d, _ in seen)


def test_reset_forgets_the_estimate_and_the_first_step_is_lees_law():
    ctrl = SE3PositionController(M, G)
    point_mass(ctrl, T=3.0, force=(1.0, 0.5, 0.0))
    assert np.abs(ctrl.d_hat).max() > 0.1
    ctrl.reset()
    assert ctrl.d_hat == (0.0, 0.0, 0.0)
    plain = SE3PositionController(M, G, disturbance_observer=False)
    st = VehicleState(0.0, (0.1, 0.2, 1.9), (0.3, -0.1, 0.0), (1.0, 0.0, 0.0, 0.0))
    ref = Reference(0.0, tuple(TARGET), (0.1, 0.0, 0.0), (0.0, 0.2, 0.0))
    assert ctrl.update(st, ref) == plain.update(st, ref)


def test_the_observer_is_the_stacks_one_and_off_is_memoryless():
    ctrl = SE3PositionController(M, G)
    assert type(ctrl._dob) is DisturbanceObserver
    plain = SE3PositionController(M, G, disturbance_observer=False)
    point_mass(plain, T=1.0, force=(1.0, 0.0, 0.0))
    assert plain.d_hat == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("kw, name", [({"observer_bandwidth": 0.0}, "observer_bandwidth"),
                                      ({"observer_bandwidth": 200.0}, "observer_bandwidth"),
                                      ({"observer_max_accel": 0.0}, "observer_max_accel"),
                                      ({"observer_max_accel": math.inf}, "observer_max_accel"),
                                      ({"disturbance_observer": "yes"},
                                       "disturbance_observer")])
def test_bad_observer_settings_are_refused_with_the_name(kw, name):
    with pytest.raises(ValueError, match=name):
        SE3PositionController(M, G, **kw)


def test_the_node_parameters_are_typed_with_the_observers_ranges():
    p = SE3PositionParams()
    ctrl = POSITION.build(p)
    assert p.disturbance_observer is True and ctrl.observer.enabled
    assert (ctrl.observer.bandwidth, ctrl.observer.max_accel) == (15.0, 5.0)
    off = POSITION.build(SE3PositionParams(disturbance_observer=False))
    assert not off.observer.enabled
    decl = {d.name: d for d in declared(SE3PositionParams)}
    assert isinstance(decl["disturbance_observer"].default, bool)
    assert (decl["observer_bandwidth"].low, decl["observer_bandwidth"].high) == BANDWIDTH_RANGE
    assert (decl["observer_max_accel"].low, decl["observer_max_accel"].high) == MAX_ACCEL_RANGE


def test_a_wrong_mass_keeps_the_loop_stable_per_axis():
    """One axis, ideal attitude, beta = model mass / true mass: the polynomial of
    docs/se3.md, s^4 + (2L + b kv) s^3 + b (kx + 2 L kv + L^2) s^2 + b (2 L kx + L^2 kv) s
    + b L^2 kx, has its roots in the left half-plane for true masses from half to twice
    the model's, on every axis of the default gains and for L from 1 to 100 rad/s."""
    for kx, kv in ((6.0, 4.0), (8.0, 5.0)):
        for L in (1.0, 15.0, 100.0):
            for beta in np.linspace(0.5, 2.0, 16):
                poly = [1.0, 2 * L + beta * kv, beta * (kx + 2 * L * kv + L * L),
                        beta * (2 * L * kx + L * L * kv), beta * L * L * kx]
                assert np.roots(poly).real.max() < 0.0, (kx, kv, L, beta)


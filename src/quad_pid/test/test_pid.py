"""quad_pid.pid against independent oracles: scipy's rotations, a point mass and a rigid body
integrated here with scipy (not the plant's dynamics), closed-form equilibria, and runs of
the same law with its anti-windup removed."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

import quad_pid.pid as pid
from quad_core.rotation import euler_to_quat
from quad_core.types import Reference, VehicleState
from quad_core.so3 import euler_zyx
from quad_pid.pid import (PidAttitudeController, PidAttitudeGains, PidPositionController,
                          PidPositionGains, body_z_to_attitude, quat_from_matrix)

RNG = np.random.default_rng(29)
M, G = 1.8, 9.81
J = np.array([0.022, 0.022, 0.0439])
DT = 0.01


def random_R():
    return Rotation.random(random_state=RNG).as_matrix()


def zyx(phi, theta, psi):
    return Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()


def hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def no_anti_windup(integral, rate, dt, cut, bound):
    """The plain integrator: no conditional integration, no clamp."""
    return integral + rate * dt


# -- helpers -------------------------------------------------------------------------------

def test_zyx_angles_and_quaternion_are_scipys():
    for _ in range(100):
        phi, theta, psi = RNG.uniform(-1.5, 1.5), RNG.uniform(-1.5, 1.5), RNG.uniform(-3, 3)
        np.testing.assert_allclose(euler_zyx(zyx(phi, theta, psi)), (phi, theta, psi),
                                   atol=1e-12)
        R = random_R()
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        expect = np.array([w, x, y, z]) * (1.0 if w >= 0.0 else -1.0)
        np.testing.assert_allclose(quat_from_matrix(R), expect, atol=1e-12)
    # Every branch of Shepperd's method: rotations by pi about each axis, and the identity.
    for R in (np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
              np.diag([-1.0, -1.0, 1.0]), np.eye(3)):
        q = quat_from_matrix(R)
        np.testing.assert_allclose(Rotation.from_quat([*q[1:], q[0]]).as_matrix(), R,
                                   atol=1e-14)


def test_body_z_to_attitude_keeps_the_thrust_axis_and_the_zyx_yaw():
    for _ in range(200):
        tilt, az, yaw = RNG.uniform(0.0, 1.4), RNG.uniform(-math.pi, math.pi), \
            RNG.uniform(-math.pi, math.pi)
        b3 = np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az),
                       math.cos(tilt)])
        R = body_z_to_attitude(b3, yaw)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R[:, 2], b3, atol=1e-14)
        assert Rotation.from_matrix(R).as_euler("ZYX")[0] == pytest.approx(yaw, abs=1e-9)


# -- position loop -------------------------------------------------------------------------

def state(p=(0.0, 0.0, 2.0), v=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), t=0.0):
    return VehicleState(t, tuple(p), tuple(v), euler_to_quat(*euler))


def test_hover_equilibrium_asks_for_exactly_the_weight():
    ctrl = PidPositionController(M, G)
    for k in range(300):
        for yaw in (0.0, 0.7, -2.0):
            cmd = ctrl.update(state(), Reference(k * DT, (0.0, 0.0, 2.0), yaw=yaw))
            assert cmd.thrust == M * G and cmd.saturated == ()
            assert (cmd.roll, cmd.pitch) == (0.0, 0.0)
            assert cmd.yaw == pytest.approx(yaw, abs=1e-15)
    np.testing.assert_array_equal(ctrl.integral, 0.0)


def test_thrust_is_the_desired_force_along_the_current_body_axis():
    # At the reference the desired force is m g e3; a body tilted by a carries m g cos(a).
    ctrl = PidPositionController(M, G)
    for a in (0.1, 0.4, 1.0):
        cmd = ctrl.update(state(euler=(a, 0.0, 0.3)), Reference(0.0, (0.0, 0.0, 2.0)))
        assert cmd.thrust == pytest.approx(M * G * math.cos(a), rel=1e-12)
        ctrl.reset()


def test_small_errors_give_the_cascade_gains():
    g = PidPositionGains()
    ctrl = PidPositionController(M, G, g)
    d = 0.01
    # A position error along x: v_sp = kp d, a = kv kp d, so the pitch is atan(kv kp d / g);
    # level, the vehicle's b3 is e3, so U1 is the vertical part of F: the weight.
    cmd = ctrl.update(state(p=(-d, 0.0, 2.0)), Reference(0.0, (0.0, 0.0, 2.0)))
    assert cmd.pitch == pytest.approx(math.atan(g.kv_xy * g.kp_xy * d / G), rel=1e-12)
    assert cmd.roll == pytest.approx(0.0, abs=1e-15) and cmd.thrust == pytest.approx(M * G)
    # A velocity error along +y asks for -y acceleration: positive roll (b3 = Rx(phi) e3).
    ctrl.reset()
    cmd = ctrl.update(state(v=(0.0, d, 0.0)), Reference(0.0, (0.0, 0.0, 2.0)))
    assert cmd.roll == pytest.approx(math.atan(g.kv_xy * d / G), rel=1e-9)
    # An altitude error: U1 = m (g + kv_z kp_z d).
    ctrl.reset()
    cmd = ctrl.update(state(p=(0.0, 0.0, 2.0 - d)), Reference(0.0, (0.0, 0.0, 2.0)))
    assert cmd.thrust == pytest.approx(M * (G + g.kv_z * g.kp_z * d), rel=1e-12)


def test_reference_feedforward_alone_flies_the_reference():
    # On the reference (position and velocity), F = m (a_d + g e3): b3d along a_d + g e3.
    ctrl = PidPositionController(M, G)
    for _ in range(100):
        ctrl.reset()
        v = tuple(RNG.uniform(-1.0, 1.0, 3))
        a = RNG.uniform(-2.0, 2.0, 3)
        yaw = float(RNG.uniform(-3.0, 3.0))
        cmd = ctrl.update(state(v=v), Reference(0.0, (0.0, 0.0, 2.0), v, tuple(a), yaw))
        assert cmd.saturated == ()
        Rd = zyx(cmd.roll, cmd.pitch, cmd.yaw)
        f = a + (0.0, 0.0, G)
        np.testing.assert_allclose(Rd[:, 2], f / np.linalg.norm(f), atol=1e-12)
        assert cmd.yaw == pytest.approx(yaw, abs=1e-12)
        assert cmd.thrust == pytest.approx(M * f[2], rel=1e-12)


def test_velocity_setpoint_is_limited():
    big = PidPositionController(M, G, max_tilt=math.radians(85.0), max_thrust=1e4,
                                max_velocity_xy=1.5, max_velocity_z=0.5)
    kv_xy, kv_z = big.gains.kv_xy, big.gains.kv_z
    cmd = big.update(state(), Reference(0.0, (30.0, 40.0, 2.0)))
    assert cmd.saturated == ("velocity",)
    # a = kv * 1.5 m/s along (0.6, 0.8): the tilt is atan(kv 1.5 / g) towards it.
    Rd = zyx(cmd.roll, cmd.pitch, cmd.yaw)
    tilt = math.atan(kv_xy * 1.5 / G)
    np.testing.assert_allclose(Rd[:, 2], (0.6 * math.sin(tilt), 0.8 * math.sin(tilt),
                                          math.cos(tilt)), atol=1e-12)
    for dz, vz in ((50.0, 0.5), (-50.0, -0.5)):
        big.reset()
        cmd = big.update(state(), Reference(0.0, (0.0, 0.0, 2.0 + dz)))
        assert cmd.saturated == ("velocity",)
        assert cmd.thrust == pytest.approx(M * (G + kv_z * vz), rel=1e-12)


def test_tilt_thrust_and_descent_limits():
    ctrl = PidPositionController(M, G)
    cmd = ctrl.update(state(), Reference(0.0, (50.0, -20.0, 2.0)))
    assert "tilt" in cmd.saturated
    tilt = math.acos(zyx(cmd.roll, cmd.pitch, cmd.yaw)[2, 2])
    assert tilt == pytest.approx(math.radians(35.0), abs=1e-12)
    # Altitude first: the vertical force is untouched by the tilt limit (U1 = m g when level).
    assert cmd.thrust == pytest.approx(M * G, rel=1e-12)
    ctrl.reset()
    cmd = ctrl.update(state(v=(0.0, 0.0, -20.0)), Reference(0.0, (0.0, 0.0, 2.0)))
    assert "thrust" in cmd.saturated and cmd.thrust == pytest.approx(33.9, rel=1e-12)
    ctrl.reset()
    cmd = ctrl.update(state(v=(5.0, 0.0, -20.0)), Reference(0.0, (0.0, 0.0, 2.0)))
    assert "thrust" in cmd.saturated and cmd.thrust == pytest.approx(33.9, rel=1e-12)
    assert (cmd.roll, cmd.pitch) == pytest.approx((0.0, 0.0), abs=1e-12)
    ctrl.reset()
    cmd = ctrl.update(state(v=(0.0, 0.0, 20.0)), Reference(0.0, (0.0, 0.0, 2.0)))
    assert "descent" in cmd.saturated and cmd.thrust == pytest.approx(0.05 * M * G, rel=1e-12)
    # Near the thrust limit the horizontal part is cut by |F| <= max_thrust, not by the tilt.
    ctrl = PidPositionController(M, G, max_tilt=math.radians(80.0), max_thrust=25.0)
    cmd = ctrl.update(state(v=(-3.0, 0.0, 0.0)), Reference(0.0, (0.0, 0.0, 2.0)))
    assert "thrust" in cmd.saturated and "tilt" not in cmd.saturated
    assert cmd.thrust == pytest.approx(M * G, rel=1e-12)          # F_z kept
    assert math.hypot(M * G * math.tan(cmd.pitch), M * G) == pytest.approx(25.0, rel=1e-12)


def test_integrator_is_the_integral_of_the_velocity_error_up_to_its_clamp():
    g = PidPositionGains(ki_xy=10.0, ki_z=20.0)
    ctrl = PidPositionController(M, G, g, integral_limit=0.5)
    e = np.array([0.02, -0.02, 0.03])                 # m/s, held: nothing saturates
    for k in range(301):
        ctrl.update(state(v=-e), Reference(k * DT, (0.0, 0.0, 2.0)))
        n = k                                         # the first call does not integrate
        expect = np.clip(np.array([g.ki_xy, g.ki_xy, g.ki_z]) * e * n * DT, -0.5, 0.5)
        np.testing.assert_allclose(ctrl.integral, expect, atol=1e-12)
    assert np.all(np.abs(ctrl.integral) == 0.5)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.integral, 0.0)
    fresh = PidPositionController(M, G, g, integral_limit=0.5)
    args = (state(v=(0.1, 0.0, 0.0)), Reference(7.0, (0.0, 0.0, 2.0)))
    assert ctrl.update(*args) == fresh.update(*args)


def test_repeated_times_and_gaps_do_not_integrate():
    ctrl = PidPositionController(M, G)
    st = state(v=(0.0, 0.0, -0.1))
    ctrl.update(st, Reference(1.0, (0.0, 0.0, 2.0)))
    ctrl.update(st, Reference(1.0, (0.0, 0.0, 2.0)))
    ctrl.update(st, Reference(0.5, (0.0, 0.0, 2.0)))
    ctrl.update(st, Reference(2.0, (0.0, 0.0, 2.0)))          # 1 s after the last: a gap
    np.testing.assert_array_equal(ctrl.integral, 0.0)
    ctrl.update(st, Reference(2.01, (0.0, 0.0, 2.0)))
    assert ctrl.integral[2] == pytest.approx(ctrl.gains.ki_z * 0.1 * 0.01, rel=1e-9)


def test_derivative_acts_on_the_measured_acceleration_without_kick():
    g = PidPositionGains(ki_xy=0.0, ki_z=0.0, kd_xy=0.3, kd_z=0.4, tau_d=0.05)
    with_d = PidPositionController(M, G, g)
    without = PidPositionController(M, G, PidPositionGains(ki_xy=0.0, ki_z=0.0))
    # A step of the position reference at constant velocity: the D term stays zero.
    for k in range(50):
        ref = Reference(k * DT, (0.0, 0.0, 2.0 if k < 25 else 2.3))
        st = state(v=(0.0, 0.0, 0.2))
        assert with_d.update(st, ref) == without.update(st, ref)
    # A constant vertical acceleration of 0.5 m/s^2 (an exact ramp of v): once the low-pass
    # settles the D term is -kd_z 0.5 m/s^2, so U1 differs by -m kd_z 0.5.
    with_d.reset()
    without.reset()
    for k in range(200):
        st = state(v=(0.0, 0.0, -0.5 + 0.5 * k * DT))
        ref = Reference(k * DT, (0.0, 0.0, 2.0))
        diff = with_d.update(st, ref).thrust - without.update(st, ref).thrust
    assert diff == pytest.approx(-M * 0.4 * 0.5, rel=1e-9)


def point_mass_climb(T=8.0):
    """A point mass under U1 along e3 (attitude level), m z'' = U1 - m g, integrated by scipy
    between control steps; the climb of 4 m saturates the thrust. Returns (z, I_z, thrust
    saturated) per step."""
    ctrl = PidPositionController(M, G, max_thrust=1.3 * M * G, max_velocity_z=4.0)
    x = np.array([0.0, 0.0])
    zs, integrals, saturated = [], [], []
    for k in range(int(round(T / DT))):
        cmd = ctrl.update(state(p=(0.0, 0.0, x[0]), v=(0.0, 0.0, x[1])),
                          Reference(k * DT, (0.0, 0.0, 4.0)))
        x = solve_ivp(lambda _, s: (s[1], cmd.thrust / M - G), (0.0, DT), x,
                      rtol=1e-10, atol=1e-12).y[:, -1]
        zs.append(x[0])
        integrals.append(ctrl.integral[2])
        saturated.append("thrust" in cmd.saturated)
    return np.array(zs), np.array(integrals), np.array(saturated)


def test_position_integrator_does_not_wind_up_while_the_thrust_saturates(monkeypatch):
    z, i_z, sat = point_mass_climb()
    monkeypatch.setattr(pid, "_integrate", no_anti_windup)
    z_naive, i_naive, sat_naive = point_mass_climb()
    first = slice(0, 50)
    assert np.all(sat[first]) and np.all(sat_naive[first])      # 0.5 s at max_thrust
    assert np.all(i_z[first] == 0.0) and i_naive[first][-1] > 5.0
    overshoot, overshoot_naive = z.max() - 4.0, z_naive.max() - 4.0
    assert overshoot < 0.3 * overshoot_naive, (overshoot, overshoot_naive)
    # ...and what it integrated unwinds: at rest on the target after a few seconds.
    assert abs(z[-1] - 4.0) < 1e-3 and abs(i_z[-1]) < 1e-2
    assert abs(z_naive[-1] - 4.0) > 10.0 * abs(z[-1] - 4.0)


@pytest.mark.parametrize("bad, name", [
    (dict(mass=0.0), "mass"), (dict(gravity=-9.81), "gravity"),
    (dict(max_tilt=math.radians(95.0)), "max_tilt"), (dict(max_thrust=10.0), "max_thrust"),
    (dict(max_velocity_xy=0.0), "max_velocity_xy"), (dict(max_velocity_z=math.inf),
                                                     "max_velocity_z"),
    (dict(integral_limit=-1.0), "integral_limit"),
    (dict(gains=PidPositionGains(kp_xy=-1.0)), "kp_xy"),
    (dict(gains=PidPositionGains(kv_z=0.0)), "kv_z"),
    (dict(gains=PidPositionGains(ki_z=math.nan)), "ki_z"),
    (dict(gains=PidPositionGains(kd_xy=-0.1)), "kd_xy"),
    (dict(gains=PidPositionGains(tau_d=-0.01)), "tau_d"),
])
def test_bad_position_settings_are_refused_by_name(bad, name):
    args = dict(mass=M, gravity=G) | bad
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        PidPositionController(**args)


# -- attitude loop -------------------------------------------------------------------------

def test_a_pure_yaw_error_gives_a_pure_yaw_torque():
    g = PidAttitudeGains()
    for a in (0.3, -0.3):
        ctrl = PidAttitudeController()
        M_ = ctrl.update(0.0, np.eye(3), (0.0, 0.0, 0.0), zyx(0.0, 0.0, a))
        assert M_[0] == 0.0 and M_[1] == 0.0 and math.copysign(1.0, M_[2]) == math.copysign(1.0, a)
        # The weight w only shapes large errors: kp_yaw/w * 2 sin(w a / 2) ~ kp_yaw a.
        assert M_[2] == pytest.approx(J[2] * g.rate_p[2] * g.kp[2] * a, rel=2e-3)


@pytest.mark.parametrize("axis", [0, 1])
def test_a_pure_tilt_error_gives_a_torque_about_its_axis(axis):
    g = PidAttitudeGains()
    ctrl = PidAttitudeController()
    angles = [0.0, 0.0, 0.0]
    angles[axis] = 0.2
    M_ = ctrl.update(0.0, np.eye(3), (0.0, 0.0, 0.0), zyx(*angles))
    expect = np.zeros(3)
    expect[axis] = J[axis] * g.rate_p[axis] * g.kp[axis] * 2.0 * math.sin(0.1)
    np.testing.assert_allclose(M_, expect, rtol=1e-12, atol=1e-15)


def rigid_body(ctrl, R0, W0, Rd_of_t, T=4.0, disturbance=(0.0, 0.0, 0.0)):
    """Euler's equations J W' = M + d - W x J W and R' = R hat(W), integrated by scipy
    between control steps (torque held); returns the (R, W) per step."""
    R, W = R0, np.asarray(W0, dtype=float)
    d = np.asarray(disturbance, dtype=float)
    out = []
    for k in range(int(round(T / DT))):
        u = ctrl.update(k * DT, R, W, Rd_of_t(k * DT))

        def f(_, x):
            Rm, w = x[:9].reshape(3, 3), x[9:]
            return np.concatenate(((Rm @ hat(w)).ravel(), (u + d - np.cross(w, J * w)) / J))
        x = solve_ivp(f, (0.0, DT), np.concatenate((R.ravel(), W)), rtol=1e-10,
                      atol=1e-12).y[:, -1]
        U, _, Vt = np.linalg.svd(x[:9].reshape(3, 3))          # back onto SO(3)
        R, W = U @ Vt, x[9:]
        out.append((R, W))
    return out


def angle_between(R, Rd):
    return math.degrees(Rotation.from_matrix(Rd.T @ R).magnitude())


@pytest.mark.parametrize("angle_deg", [30.0, 90.0])
def test_attitude_loop_brings_a_rigid_body_to_rest(angle_deg):
    for _ in range(3):
        Rd = random_R()
        n = RNG.normal(size=3)
        R0 = Rd @ Rotation.from_rotvec(math.radians(angle_deg) * n / np.linalg.norm(n)) \
            .as_matrix()
        ctrl = PidAttitudeController()
        R, W = rigid_body(ctrl, R0, RNG.uniform(-0.5, 0.5, 3), lambda t: Rd, T=6.0)[-1]
        assert angle_between(R, Rd) < 0.01 and np.linalg.norm(W) < 1e-3


def test_yaw_weight_gives_the_thrust_axis_priority():
    # 30 deg of tilt and 90 deg of yaw at once. With the yaw weighted down (0.4) the thrust
    # axis is aligned sooner than with the full attitude error (weight 1) and stays aligned
    # while the heading, still well off, follows.
    R0 = zyx(math.radians(30.0), 0.0, math.radians(90.0))
    runs = {}
    for w in (0.4, 1.0):
        ctrl = PidAttitudeController(gains=PidAttitudeGains(yaw_weight=w))
        traj = rigid_body(ctrl, R0, (0.0, 0.0, 0.0), lambda t: np.eye(3), T=4.0)
        tilt = np.array([math.degrees(math.acos(min(1.0, R[2, 2]))) for R, _ in traj])
        yaw = np.array([abs(math.degrees(euler_zyx(R)[2])) for R, _ in traj])
        k = int(np.argmax(tilt < 1.0))                       # first step with b3 within 1 deg
        runs[w] = (k, yaw[k], tilt[k:].max(), yaw[-1])
    (k, yaw_k, tilt_after, yaw_end), (k1, yaw_k1, _, _) = runs[0.4], runs[1.0]
    assert 0 < k < k1 and yaw_k > yaw_k1 + 3.0, runs
    assert tilt_after < 1.0 and yaw_end < 1.0, runs


def test_rate_integrator_rejects_a_constant_disturbance_torque():
    d = np.array([0.08, -0.05, 0.04])                     # N m, body
    R0 = zyx(0.1, -0.1, 0.2)
    final = {}
    for name, gains in (("pid", PidAttitudeGains()),
                        ("pd", PidAttitudeGains(rate_i=(0.0, 0.0, 0.0)))):
        ctrl = PidAttitudeController(gains=gains)
        R, W = rigid_body(ctrl, R0, (0.0, 0.0, 0.0), lambda t: R0, T=8.0, disturbance=d)[-1]
        final[name] = (R, W, ctrl)
    R, W, ctrl = final["pid"]
    assert angle_between(R, R0) < 1e-3 and np.linalg.norm(W) < 1e-4
    np.testing.assert_allclose(ctrl.integral, -d, atol=1e-5)     # it holds the disturbance
    # Without it the rate loop settles where its P term balances d: a roll offset of
    # d_x / (J_x rate_p kp) (the error vector is 2 sin(theta/2) n ~ theta n).
    R, W, _ = final["pd"]
    g = PidAttitudeGains()
    e = Rotation.from_matrix(R0.T @ R).as_rotvec()
    assert e[0] == pytest.approx(d[0] / (J[0] * g.rate_p[0] * g.kp[0]), rel=0.02)


def test_rate_integrator_does_not_wind_up_while_the_torque_saturates(monkeypatch):
    # Caught tumbling at 10 rad/s about x with 0.5 N m of roll torque: the brake is clipped
    # for about half a second, a rate error the plain integrator stores and then releases.
    def run():
        ctrl = PidAttitudeController(torque_max=(0.5, 0.5, 0.5), integral_limit=10.0)
        traj = rigid_body(ctrl, np.eye(3), (10.0, 0.0, 0.0), lambda t: np.eye(3), T=4.0)
        return (np.array([W[0] for _, W in traj]),
                np.array([angle_between(R, np.eye(3)) for R, _ in traj]), ctrl)
    p, err, ctrl = run()
    monkeypatch.setattr(pid, "_integrate", no_anti_windup)
    p_naive, err_naive, _ = run()
    max_rate = ctrl.max_rate[0]
    # With anti-windup the way back runs at the rate limit (up to the torque-limited braking
    # around it); the stored integral drives the plain one far beyond.
    assert -p.min() < 1.02 * max_rate and -p_naive.min() > 2.0 * max_rate
    assert err[-1] < 0.02 and err[-1] < 0.5 * err_naive[-1]
    assert abs(ctrl.integral[0]) < 1e-3


def test_rate_integrator_is_clamped():
    ctrl = PidAttitudeController(integral_limit=0.05)
    for k in range(500):                               # a rate error held: no saturation
        ctrl.update(k * DT, np.eye(3), (0.0, 0.0, -0.5), np.eye(3))
    np.testing.assert_allclose(ctrl.integral, (0.0, 0.0, 0.05), atol=1e-15)


def test_rate_derivative_acts_on_the_measured_rate():
    # A constant angular acceleration of 2 rad/s^2 about x, no setpoint change: the D term
    # settles at -J_x rate_d 2 (compared with the same loop without D; no integrator).
    g_d = PidAttitudeGains(rate_i=(0.0, 0.0, 0.0), rate_d=(0.1, 0.0, 0.0), tau_d=0.02)
    with_d = PidAttitudeController(gains=g_d)
    without = PidAttitudeController(gains=PidAttitudeGains(rate_i=(0.0, 0.0, 0.0)))
    for k in range(100):
        W = (2.0 * k * DT, 0.0, 0.0)
        diff = with_d.update(k * DT, np.eye(3), W, np.eye(3)) \
            - without.update(k * DT, np.eye(3), W, np.eye(3))
    np.testing.assert_allclose(diff, (-J[0] * 0.1 * 2.0, 0.0, 0.0), rtol=1e-9, atol=1e-15)


def test_attitude_loop_tracks_a_turning_setpoint_with_its_rate_feedforward():
    rate = 0.8                                           # rad/s about world z

    def Rd_of_t(t):
        return Rotation.from_rotvec([0.0, 0.0, rate * t]).as_matrix() @ zyx(0.2, 0.0, 0.0)
    errs = {}
    for ff in (True, False):
        ctrl = PidAttitudeController(feedforward=ff)
        R, _ = rigid_body(ctrl, Rd_of_t(0.0), (0.0, 0.0, 0.0), Rd_of_t, T=5.0)[-1]
        errs[ff] = angle_between(R, Rd_of_t(5.0))
    assert errs[True] < 0.05 and errs[True] < 0.01 * errs[False], errs


@pytest.mark.parametrize("bad, name", [
    (dict(inertia=(0.0, 1.0, 1.0)), r"inertia\[0\]"), (dict(torque_max=(1.0, 1.0)), "torque_max"),
    (dict(max_rate=(1.0, -1.0, 1.0)), r"max_rate\[1\]"),
    (dict(integral_limit=math.nan), "integral_limit"),
    (dict(gains=PidAttitudeGains(kp=(1.0, 1.0, 0.0))), r"kp\[2\]"),
    (dict(gains=PidAttitudeGains(yaw_weight=0.0)), "yaw_weight"),
    (dict(gains=PidAttitudeGains(rate_p=(1.0, math.inf, 1.0))), r"rate_p\[1\]"),
    (dict(gains=PidAttitudeGains(rate_i=(-1.0, 0.0, 0.0))), r"rate_i\[0\]"),
    (dict(gains=PidAttitudeGains(rate_d=(0.0, 0.0, -1.0))), r"rate_d\[2\]"),
    (dict(gains=PidAttitudeGains(tau_d=-1.0)), "tau_d"),
])
def test_bad_attitude_settings_are_refused_by_name(bad, name):
    with pytest.raises(ValueError, match=rf"^{name}"):
        PidAttitudeController(**bad)

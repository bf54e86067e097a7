"""quad_sim.dynamics: Newton-Euler right-hand side, RK4 and its invariants."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from scipy.spatial.transform import Rotation


# Independent oracles: scipy's rotations; quaternions (w, x, y, z) as the product uses them.
def quat_matrix_np(q):
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()


def random_unit_quat(rng):
    x, y, z, w = Rotation.random(random_state=rng).as_quat()
    return np.array([w, x, y, z])


def hamilton(a, b):
    """Quaternion product a (x) b, both (w, x, y, z)."""
    aw, av = a[0], np.asarray(a[1:], dtype=float)
    bw, bv = b[0], np.asarray(b[1:], dtype=float)
    return np.concatenate(([aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)))
from quad_core.contract import omega_d, rotor_momentum_z
from quad_sim import dynamics as dyn
from quad_sim.mixer import Mixer
from quad_sim.vehicle import PAPER

# Three distinct inertias so every gyroscopic product term is exercised.
ASYM = PAPER.with_(ixx=0.02, iyy=0.031, izz=0.045)
E_Z = np.array([0.0, 0.0, 1.0])


def reference_derivative(s, u1, tau, om_d, p, f_ext=(0.0, 0.0, 0.0)):
    """Independent numpy implementation of the equations of docs/model.md §2."""
    s = np.asarray(s, dtype=float)
    v, q, w = s[3:6], s[6:10], s[10:13]
    R = quat_matrix_np(q)
    I = np.diag([p.ixx, p.iyy, p.izz])
    acc = (R @ np.array([0.0, 0.0, u1]) - p.mass * p.gravity * E_Z - p.linear_drag * v
           + np.asarray(f_ext)) / p.mass
    # Rotor momentum h = -Jr Omega_d e_z: the mixer's sigma = (-1, +1, -1, +1) turns M2, M4
    # clockwise seen from above (angular velocity -z), M1, M3 counter-clockwise (§3).
    h = -p.rotor_inertia * om_d * E_Z
    wdot = np.linalg.solve(I, -np.cross(w, I @ w) - np.cross(w, h) + np.asarray(tau))
    qdot = 0.5 * hamilton(q, np.concatenate(([0.0], w)))
    return np.concatenate((v, acc, qdot, wdot))


def random_state(rng, rate=3.0):
    return np.concatenate((rng.uniform(-5, 5, 3), rng.uniform(-2, 2, 3), random_unit_quat(rng),
                           rng.uniform(-rate, rate, 3)))


@pytest.mark.parametrize("params", [PAPER, ASYM, ASYM.with_(linear_drag=0.3)])
def test_derivative_matches_independent_implementation(params):
    rng = np.random.default_rng(20)
    for _ in range(100):
        s = random_state(rng)
        u1 = rng.uniform(0, 35)
        tau = tuple(rng.uniform(-1, 1, 3))
        om_d = rng.uniform(-300, 300)
        f_ext = tuple(rng.uniform(-3, 3, 3))
        got = np.array(dyn.derivative(tuple(s), u1, tau, om_d, params, f_ext))
        exp = reference_derivative(s, u1, tau, om_d, params, f_ext)
        np.testing.assert_allclose(got, exp, rtol=1e-12, atol=1e-12)


def spin_axes(frame="plus", p=PAPER):
    """Each rotor's spin direction along body z (+1: angular velocity +z), from physics: the
    motor drives its rotor along the spin against the air drag, so the reaction torque on
    the body, the sign of the rotor's entry in the mixer's yaw row, is against the spin."""
    return -np.sign(Mixer.from_params(p.with_(frame=frame)).matrix[3])


def rotor_h(rotors, p=PAPER, frame="plus"):
    """Body-frame angular momentum of the spinning rotors (their spin relative to the body)."""
    return p.rotor_inertia * float(spin_axes(frame, p) @ np.asarray(rotors, dtype=float)) * E_Z


def test_gyroscopic_term_sign():
    # Only M2 turns (Omega_d = +100 rad/s). Its yaw reaction on the body is +z (eq. 10), so it
    # spins clockwise seen from above: h = -Jr 100 e_z. Rolling at p = 2 rad/s, the body
    # equation I w_dot = -w x h gives I q_dot = -Jr p Omega_d: the pitch rate goes negative.
    rotors = (0.0, 100.0, 0.0, 0.0)
    h = rotor_h(rotors)
    assert h[2] < 0.0
    w = np.array([2.0, 0.0, 0.0])
    s = (0, 0, 0, 0, 0, 0, 1, 0, 0, 0, *w)
    d = dyn.derivative(s, 0.0, (0, 0, 0), omega_d(rotors), PAPER)
    I = np.diag([PAPER.ixx, PAPER.iyy, PAPER.izz])
    np.testing.assert_allclose(d[10:13], np.linalg.solve(I, -np.cross(w, h)), rtol=1e-14)
    assert d[11] == pytest.approx(-PAPER.rotor_inertia * 2.0 * 100.0 / PAPER.iyy, rel=1e-14)
    assert d[10] == 0.0 and d[12] == 0.0


@pytest.mark.parametrize("frame", ["plus", "x"])
def test_rotor_momentum_from_spin_is_minus_jr_omega_d(frame):
    # The one h of quad_core.contract, the mixer's spins and the plant's Omega_d agree.
    rng = np.random.default_rng(23)
    for _ in range(20):
        rotors = rng.uniform(100.0, 1000.0, 4)
        h = rotor_h(rotors, frame=frame)
        assert h[2] == pytest.approx(-PAPER.rotor_inertia * omega_d(rotors), rel=1e-12)
        assert rotor_momentum_z(rotors, PAPER.rotor_inertia) == pytest.approx(h[2], rel=1e-12)


def test_single_rotor_precession_matches_two_body_simulation():
    """The mixer's yaw reaction of M2 alone and the precession it produces under a roll rate
    agree with body + spinning disc integrated independently: no torque acts on the pair,
    so their world angular momentum L = R (I w + Jr w_rel e_z) is constant; the attitude
    follows from R_dot = R [w]x with w = I^-1 (R^T L - Jr w_rel e_z)."""
    p = ASYM
    I = np.diag([p.ixx, p.iyy, p.izz])
    rotors = (0.0, 2000.0, 0.0, 0.0)
    w_rel = 2000.0 * spin_axes()[1]            # M2's spin, rad/s along body z: -2000
    h = p.rotor_inertia * w_rel * E_Z
    w0 = np.array([3.0, 0.0, 0.5])
    L = I @ w0 + h                              # world = body at t = 0

    def rhs(t, y):
        R = y.reshape(3, 3)
        w = np.linalg.solve(I, R.T @ L - h)
        wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        return (R @ wx).ravel()

    T, n = 0.5, 500
    ts = np.linspace(0.0, T, n + 1)
    sol = solve_ivp(rhs, (0.0, T), np.eye(3).ravel(), t_eval=ts, rtol=1e-11, atol=1e-12,
                    method="DOP853")
    w_ref = np.array([np.linalg.solve(I, y.reshape(3, 3).T @ L - h) for y in sol.y.T])
    traj = integrate([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, *w0], T, T / n, om_d=omega_d(rotors), p=p)
    np.testing.assert_allclose(traj[:, 10:13], w_ref, atol=1e-7)
    # The precession: rolling (p > 0) with M2 spinning clockwise drives the pitch rate q < 0.
    assert w_ref[10, 1] < -0.01 and traj[10, 11] < -0.01


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5])
def test_hover_is_equilibrium(yaw):
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    s = (1.0, -2.0, 3.0, 0.0, 0.0, 0.0, *q, 0.0, 0.0, 0.0)
    d = dyn.derivative(s, PAPER.mass * PAPER.gravity, (0.0, 0.0, 0.0), 0.0, PAPER)
    np.testing.assert_allclose(d, 0.0, atol=1e-14)


def integrate(s, T, h, u1=0.0, tau=(0.0, 0.0, 0.0), om_d=0.0, p=ASYM, f_ext=(0.0, 0.0, 0.0)):
    n = int(round(T / h))
    traj = [list(s)]
    for _ in range(n):
        s = dyn.rk4_step(s, h, u1, tau, om_d, p, f_ext)
        traj.append(s)
    return np.array(traj)


def test_free_fall_energy_conserved():
    s0 = [0.0, 0.0, 10.0, 1.5, -0.7, 3.0, *random_unit_quat(np.random.default_rng(21)),
          2.0, -1.0, 3.0]
    traj = integrate(s0, 2.0, 0.001)
    e0 = dyn.energy(s0, ASYM)
    energies = np.array([dyn.energy(s, ASYM) for s in traj])
    assert np.max(np.abs(energies - e0)) <= 1e-6 * abs(e0)
    # And the centre of mass follows the free-fall parabola exactly (RK4 is exact there).
    T = 2.0
    np.testing.assert_allclose(traj[-1][0:3], [1.5 * T, -0.7 * T, 10 + 3 * T - 0.5 * 9.81 * T * T],
                               atol=1e-9)


@pytest.mark.parametrize("rotors", [(0.0,) * 4, (400.0, 1400.0, 300.0, 1300.0)])
def test_torque_free_rotation_invariants(rotors):
    rng = np.random.default_rng(22)
    w0 = np.array([3.0, -2.0, 5.0])
    s0 = [0, 0, 0, 0, 0, 0, *random_unit_quat(rng), *w0]
    I = np.diag([ASYM.ixx, ASYM.iyy, ASYM.izz])
    om_d = omega_d(rotors)                         # 0 or 2000 rad/s
    h_rotor = rotor_h(rotors, ASYM)                # rotor angular momentum from the spins
    traj = integrate(s0, 2.0, 0.001, om_d=om_d)

    def ke(w):
        return 0.5 * w @ I @ w

    def H_world(s):
        return quat_matrix_np(s[6:10]) @ (I @ s[10:13] + h_rotor)

    k0, H0 = ke(w0), H_world(np.array(s0, dtype=float))
    for s in traj[::50]:
        assert ke(s[10:13]) == pytest.approx(k0, rel=1e-6)
        H = H_world(s)
        assert np.linalg.norm(H) == pytest.approx(np.linalg.norm(H0), rel=1e-6)
        np.testing.assert_allclose(H, H0, atol=1e-6 * np.linalg.norm(H0))
    # The motion is a genuine tumble, so the invariants are not trivially constant.
    w_end = traj[-1][10:13]
    assert np.linalg.norm(w_end - w0) > 0.1
    if om_d:
        # The gyroscopic coupling is visible: |I w| alone is not conserved.
        norms = [np.linalg.norm(I @ s[10:13]) for s in traj]
        assert max(norms) - min(norms) > 1e-3 * np.linalg.norm(I @ w0)


def test_rk4_fourth_order_convergence():
    rng = np.random.default_rng(23)
    s0 = list(random_state(rng, rate=4.0))
    args = (14.0, (0.05, -0.03, 0.01), 150.0, ASYM.with_(linear_drag=0.2), (0.5, -0.2, 0.1))
    T = 1.0

    def f(_, y):
        return dyn.derivative(y, *args)

    ref = solve_ivp(f, (0.0, T), s0, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    ref[6:10] /= np.linalg.norm(ref[6:10])
    errs = []
    for h in (0.05, 0.025, 0.0125):
        s = s0
        for _ in range(int(round(T / h))):
            s = dyn.rk4_step(s, h, *args)
        errs.append(np.max(np.abs(np.array(s) - ref)))
    assert errs[0] > 1e-8        # large enough to be far above roundoff
    for a, b in zip(errs, errs[1:]):
        assert 12.0 < a / b < 20.0       # ~16 = 2^4
        assert math.log2(a / b) == pytest.approx(4.0, abs=0.3)


def test_quaternion_stays_unit():
    rng = np.random.default_rng(24)
    s = list(random_state(rng, rate=20.0))
    for _ in range(500):
        s = dyn.rk4_step(s, 0.01, 10.0, (0.2, -0.1, 0.05), 500.0, ASYM)
        assert math.fsum(c * c for c in s[6:10]) == pytest.approx(1.0, abs=1e-14)


def textbook_rk4_step(s, h, u1, tau, om_d, p, f_ext):
    """Classical RK4 written plainly on top of derivative(): what rk4_steps fuses."""
    k1 = dyn.derivative(s, u1, tau, om_d, p, f_ext)
    k2 = dyn.derivative([a + 0.5 * h * b for a, b in zip(s, k1)], u1, tau, om_d, p, f_ext)
    k3 = dyn.derivative([a + 0.5 * h * b for a, b in zip(s, k2)], u1, tau, om_d, p, f_ext)
    k4 = dyn.derivative([a + h * b for a, b in zip(s, k3)], u1, tau, om_d, p, f_ext)
    out = [a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4)]
    n = math.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
    return out[:6] + [v / n for v in out[6:10]] + out[10:]


@pytest.mark.parametrize("params", [PAPER, ASYM.with_(linear_drag=0.3)])
def test_fused_rk4_is_bit_identical_to_textbook_rk4(params):
    """The fused hot loop rounds exactly like RK4 on derivative(), step after step."""
    rng = np.random.default_rng(25)
    for _ in range(20):
        s = [float(v) for v in random_state(rng, rate=5.0)]
        args = (float(rng.uniform(0, 35)), tuple(float(v) for v in rng.uniform(-1, 1, 3)),
                float(rng.uniform(-300, 300)), params,
                tuple(float(v) for v in rng.uniform(-3, 3, 3)))
        ref = s
        for _ in range(7):
            ref = textbook_rk4_step(ref, 0.001, *args)
        assert dyn.rk4_steps(s, 0.001, 7, *args) == ref
        assert dyn.rk4_step(s, 0.001, *args) == textbook_rk4_step(s, 0.001, *args)

"""The offset-free option of the position loop: backstepping plus a disturbance observer.

Checked against derivations made here, not against the module: the closed-loop error ODE
and its Lyapunov function (integrated with scipy), the steady-state offset of the plain law,
the exact step response of the observer's two lags, the Hurwitz bound on the mass error,
and what the estimate does at the limits (docs/offset_free.md).
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from quad_backstepping.backstepping import PAPER_GAINS, BacksteppingController, axis_accel
from quad_core.disturbance import (BANDWIDTH as OBSERVER_BANDWIDTH,
                                   MAX_ACCEL as OBSERVER_MAX_ACCEL, thrust_direction)
from quad_core.types import Reference, VehicleState

M, G = 1.8, 9.81                                     # kg, m/s^2: Table 1
TUNED = (15.628, 3.652, 7.643, 4.166, 9.129, 3.999)   # quad_backstepping/config/tuned.yaml
DT = 0.01                                            # s, the tuned control period


def axis_gains(g):
    """(ka, kb) of x, y, z from k1..k6 (z: k1, k2; x: k3, k4; y: k5, k6)."""
    return ((g[2], g[3]), (g[4], g[5]), (g[0], g[1]))


def on(gains=TUNED, **kw):
    return BacksteppingController(M, G, gains, disturbance_observer=True, **kw)


def quat_of(cmd):
    """(w, x, y, z) of R = Rz(psi) Ry(theta) Rx(phi), by scipy (independent of the module)."""
    x, y, z, w = Rotation.from_euler("ZYX", [cmd.yaw, cmd.pitch, cmd.roll]).as_quat()
    return (w, x, y, z)


def thrust_vector(quat):
    w, x, y, z = quat
    return Rotation.from_quat([x, y, z, w]).as_matrix()[:, 2]


class PointMass:
    """m_true p_ddot = U1 n - m_true g e_z + F, with an ideal attitude loop: over one period
    the thrust direction n moves linearly from the measured one to the commanded one, and is
    measured there at the end. Integrated exactly (n linear in time: p is a cubic)."""

    def __init__(self, mass=M, force=(0.0, 0.0, 0.0), position=(0.0, 0.0, 0.0)):
        self.m = mass
        self.f = np.asarray(force, float)
        self.p = np.asarray(position, float)
        self.v = np.zeros(3)
        self.quat = (1.0, 0.0, 0.0, 0.0)
        self.t = 0.0

    def state(self):
        return VehicleState(self.t, tuple(self.p), tuple(self.v), self.quat)

    def step(self, cmd, dt=DT):
        n0, q1 = thrust_vector(self.quat), quat_of(cmd)
        n1 = thrust_vector(q1)
        g = np.array([0.0, 0.0, -G]) + self.f / self.m
        k = cmd.thrust / self.m
        # a(s) = k (n0 + (n1 - n0) s/dt) + g on [0, dt]
        self.p = self.p + self.v * dt + (k * (n0 / 2 + (n1 - n0) / 6) + g / 2) * dt * dt
        self.v = self.v + (k * (n0 + n1) / 2 + g) * dt
        self.quat = q1
        self.t += dt


def hover_ref(t, pos=(0.0, 0.0, 0.0)):
    return Reference(t=t, position=pos)


def fly(ctrl, plant, seconds, ref=hover_ref, hook=None):
    cmds = []
    for k in range(int(round(seconds / DT))):
        cmd = ctrl.update(plant.state(), ref(k * DT))
        cmds.append(cmd)
        if hook:
            hook(k, ctrl, cmd)
        plant.step(cmd)
    return cmds


# --- the option off is the paper's law, bit for bit ---------------------------------------

def random_inputs(rng, n):
    for _ in range(n):
        st = VehicleState(t=0.0, position=tuple(rng.uniform(-3, 3, 3)),
                          velocity=tuple(rng.uniform(-2, 2, 3)),
                          quat=tuple(Rotation.random(random_state=rng).as_quat()[[3, 0, 1, 2]]))
        ref = Reference(t=float(rng.uniform(0, 100)), position=tuple(rng.uniform(-3, 3, 3)),
                        velocity=tuple(rng.uniform(-1, 1, 3)),
                        acceleration=tuple(rng.uniform(-1, 1, 3)),
                        yaw=float(rng.uniform(-math.pi, math.pi)))
        yield st, ref


def paper_law(ctrl, st, ref):
    """The paper's law, written out: eq. (30) per axis, then the limits."""
    k1, k2, k3, k4, k5, k6 = ctrl.gains
    a = [axis_accel(ka, kb, ref.position[i], ref.velocity[i], ref.acceleration[i],
                    st.position[i], st.velocity[i])[0]
         for i, (ka, kb) in enumerate(((k3, k4), (k5, k6), (k1, k2)))]
    return ctrl.attitude_from_accel(*a, ref.yaw, ref.t)


@pytest.mark.parametrize("gains", [PAPER_GAINS, TUNED])
def test_off_is_bit_identical_to_the_paper_law(gains):
    rng = np.random.default_rng(70)
    plain = BacksteppingController(M, G, gains)
    off = BacksteppingController(M, G, gains, disturbance_observer=False,
                                 observer_bandwidth=37.0, observer_max_accel=0.2)
    for st, ref in random_inputs(rng, 400):
        expected = paper_law(plain, st, ref)
        assert plain.update(st, ref) == expected          # dataclass ==: every float exact
        assert off.update(st, ref) == expected
        off.reset()                                        # a no-op when off
        assert off.update(st, ref) == expected
    assert off.d_hat == (0.0, 0.0, 0.0)


def test_defaults_are_off_and_documented():
    c = BacksteppingController(M, G)
    assert c.observer.enabled is False
    assert c.observer.bandwidth == OBSERVER_BANDWIDTH == 15.0
    assert c.observer.max_accel == OBSERVER_MAX_ACCEL == 5.0


def test_thrust_direction_is_R_e_z():
    rng = np.random.default_rng(71)
    for r in Rotation.random(200, random_state=rng):
        x, y, z, w = r.as_quat()
        np.testing.assert_allclose(thrust_direction((w, x, y, z)), r.as_matrix()[:, 2],
                                   atol=1e-14)


# --- offset-free under a constant force ---------------------------------------------------

@pytest.mark.parametrize("gains", [TUNED, PAPER_GAINS])
def test_constant_force_plain_law_keeps_the_derived_offset_option_removes_it(gains):
    # Plain law, p_ddot = a + d: e1_dot = -ka e1 - e2, e2_dot = e1 - kb e2 + d; at rest
    # e2 = -ka e1 and e1 (1 + ka kb) = -d: the vehicle sits F / (m (1 + ka kb)) downwind.
    F = np.array([1.0, -0.6, 0.8])
    plant = PointMass(force=F)
    fly(BacksteppingController(M, G, gains), plant, 20.0)
    offset = np.array([F[i] / (M * (1 + ka * kb)) for i, (ka, kb) in
                       enumerate(axis_gains(gains))])
    np.testing.assert_allclose(plant.p, offset, rtol=1e-6)
    plant = PointMass(force=F)
    fly(on(gains), plant, 20.0)
    assert np.abs(plant.p).max() < 1e-9
    assert np.abs(plant.v).max() < 1e-9


@pytest.mark.parametrize("mass_scale", [0.7, 0.8, 1.2, 1.4])   # |d_z| < max_accel = 5
def test_a_wrong_mass_is_absorbed(mass_scale):
    # True mass m_true = s M: d = (1/s - 1)(a + g e_z) + F/m_true depends on the command
    # a, yet the rest point still has e1 = 0 (docs/offset_free.md). At rest the thrust
    # carries s M g e_z - F, so the model's residual is d = (1 - s) g e_z + F/M.
    F = np.array([0.5, 0.3, -0.4])
    plant = PointMass(mass=M * mass_scale, force=F, position=(0.2, -0.1, 0.3))
    ctrl = on()
    fly(ctrl, plant, 20.0)
    assert np.abs(plant.p).max() < 1e-8
    d_true = (1.0 - mass_scale) * np.array([0.0, 0.0, G]) + F / M
    np.testing.assert_allclose(ctrl.d_hat, d_true, atol=1e-8)


def lags_step(L, t):
    """Step response of two first-order lags L/(s + L) in series: 1 - exp(-L t)(1 + L t)."""
    return 1.0 - math.exp(-L * t) * (1.0 + L * t)


def test_the_estimate_is_the_exact_step_response_of_two_lags():
    # With the exact model the residual of every interval is F/m whatever the law does,
    # so after k updates (the first call has no previous sample) d_hat = F/m step(L t_k).
    F = np.array([0.9, -0.45, 0.3])
    L = 7.0
    seen = []
    cmds = fly(on(observer_bandwidth=L), PointMass(force=F, position=(0.05, -0.02, 0.01)),
               1.0, hook=lambda k, c, cmd: seen.append(c.d_hat))
    assert not any(c.saturated for c in cmds)          # no limit: no bleeding
    for k, d in enumerate(seen):
        np.testing.assert_allclose(d, F / M * lags_step(L, DT * k), rtol=1e-9, atol=1e-12)


def test_tracking_a_moving_reference_is_offset_free():
    # A climbing circle (x, y sinusoids, z ramp) under wind and a 20 % heavier vehicle:
    # the remaining error is that of a slowly varying d = (beta - 1) r_ddot, tiny.
    F = np.array([1.0, 0.5, 0.0])
    w = 2 * math.pi / 20.0

    def ref(t):
        return Reference(t=t, position=(2 * math.cos(w * t), 2 * math.sin(w * t), 0.05 * t),
                         velocity=(-2 * w * math.sin(w * t), 2 * w * math.cos(w * t), 0.05),
                         acceleration=(-2 * w * w * math.cos(w * t),
                                       -2 * w * w * math.sin(w * t), 0.0))

    def worst(ctrl):
        plant = PointMass(mass=1.2 * M, force=F, position=(2.0, 0.0, 0.0))
        err = []
        fly(ctrl, plant, 30.0, ref, hook=lambda k, c, cmd: err.append(
            np.abs(np.subtract(ref(k * DT).position, plant.p))) if k * DT >= 10 else None)
        return np.max(err, axis=0)

    plain, with_dob = worst(BacksteppingController(M, G, TUNED)), worst(on())
    assert np.all(plain > 0.005)                      # mm to cm offsets without the option
    assert np.all(with_dob < 2e-4)                    # sub-millimetre with it


# --- the Lyapunov argument, on the closed-loop ODE ----------------------------------------

def test_lyapunov_function_decreases_along_the_closed_loop():
    # Continuous time, one axis: p_ddot = u + d, u = a_bs(p, v; r) - d_hat, the two lags
    # d1_dot = L (v_dot - u - d1), d_hat_dot = L (d1 - d_hat). With delta = d - d_hat,
    # delta1 = d - d1: V = (e1^2 + e2^2 + (delta^2 + delta1^2) / (kb L)) / 2 and, claimed,
    # V_dot = -ka e1^2 - kb (e2 - delta/(2 kb))^2 - 3/(4 kb) (delta - 2 delta1/3)^2
    #         - 2/(3 kb) delta1^2.
    rng = np.random.default_rng(72)
    for _ in range(12):
        ka, kb = rng.uniform(0.5, 16.0, 2)
        L = rng.uniform(0.5, 50.0)
        d = rng.uniform(-3, 3)
        A, w = rng.uniform(0.5, 3), rng.uniform(0.1, 2)

        def r(t):
            return A * math.sin(w * t), A * w * math.cos(w * t), -A * w * w * math.sin(w * t)

        def rhs(t, x):
            p, v, d1, dh = x
            a, _, _ = axis_accel(ka, kb, *r(t), p, v)
            u = a - dh
            vdot = u + d
            return [v, vdot, L * (vdot - u - d1), L * (d1 - dh)]

        def lyap(t, x):
            p, v, d1, dh = x
            _, e1, e2 = axis_accel(ka, kb, *r(t), p, v)
            dl, dl1 = d - dh, d - d1
            return (0.5 * (e1 * e1 + e2 * e2 + (dl * dl + dl1 * dl1) / (kb * L)),
                    -ka * e1 * e1 - kb * (e2 - dl / (2 * kb)) ** 2
                    - 0.75 / kb * (dl - 2 * dl1 / 3) ** 2 - 2 / (3 * kb) * dl1 * dl1)

        x0 = [rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 3), rng.uniform(-3, 3)]
        rtol, atol = 1e-11, 1e-12
        sol = solve_ivp(rhs, (0.0, 4.0), x0, method="DOP853", rtol=rtol, atol=atol,
                        dense_output=True)
        ts = np.linspace(0.0, 4.0, 801)
        V, Vdot = np.array([lyap(t, sol.sol(t)) for t in ts]).T
        assert np.all(Vdot < 0.0)
        # V of the numerical solution is off by what the solver allows the state: V is a
        # weighted sum of squares of (e1, e2, delta, delta1), linear in the state with gains
        # <= 1 + ka, so |dV| <= (1 + ka) (2 rtol V + atol sqrt(sum of weights) sqrt(2 V));
        # two samples of it bound the noise on a difference.
        weights = 2.0 + 2.0 / (kb * L)
        noise = (1.0 + ka) * (2 * rtol * V + atol * math.sqrt(weights) * np.sqrt(2 * V))
        assert np.all(np.diff(V) <= noise[:-1] + noise[1:])
        h = 1e-5
        for t in ts[1:-1:40]:
            fd = (lyap(t + h, sol.sol(t + h))[0] - lyap(t - h, sol.sol(t - h))[0]) / (2 * h)
            assert fd == pytest.approx(lyap(t, sol.sol(t))[1], rel=1e-5, abs=1e-9)
        assert V[-1] < 0.5 * V[0]


def closed_loop_matrix(ka, kb, L, beta):
    """One axis, reference 0, state (p, v, d1, d_hat): the vehicle gets beta u (beta = model
    mass / true mass), u = a_bs - d_hat = -(1 + ka kb) p - (ka + kb) v - d_hat, and the
    observer sees the residual v_dot - u = (beta - 1) u."""
    u = np.array([-(1 + ka * kb), -(ka + kb), 0.0, -1.0])
    return np.array([[0.0, 1.0, 0.0, 0.0],
                     beta * u,
                     L * (beta - 1) * u - [0.0, 0.0, L, 0.0],
                     [0.0, 0.0, L, -L]])


def char_poly(ka, kb, L, beta):
    """By transfer functions: a_bs = -K p, K = (1 + P) + c s (P = ka kb, c = ka + kb); the
    lags give d_hat = F (s^2 p - u), F = L^2/(s + L)^2, so u = -(K + F s^2) p / (1 - F) =
    -(K (s + L)^2 + L^2 s^2) p / (s (s + 2 L)); s^2 p = beta u closes the loop:
    s^4 + (2L + beta c) s^3 + beta (1 + P + 2 L c + L^2) s^2 + beta (2 L (1 + P) + L^2 c) s
    + beta L^2 (1 + P)."""
    P, c = ka * kb, ka + kb
    return [1.0, 2 * L + beta * c, beta * (1 + P + 2 * L * c + L * L),
            beta * (2 * L * (1 + P) + L * L * c), beta * L * L * (1 + P)]


def hurwitz(a):
    """Routh-Hurwitz for s^4 + a3 s^3 + a2 s^2 + a1 s + a0."""
    _, a3, a2, a1, a0 = a
    return min(a) > 0 and a3 * a2 > a1 and a3 * a2 * a1 > a1 * a1 + a3 * a3 * a0


def test_mass_error_state_space_agrees_with_the_transfer_function_derivation():
    rng = np.random.default_rng(73)
    for _ in range(300):
        ka, kb = rng.uniform(0.2, 20.0, 2)
        L = 10 ** rng.uniform(-1, 2)
        beta = 10 ** rng.uniform(-2, 1)
        ev = np.sort_complex(np.linalg.eigvals(closed_loop_matrix(ka, kb, L, beta)))
        roots = np.sort_complex(np.roots(char_poly(ka, kb, L, beta)))
        np.testing.assert_allclose(ev, roots, rtol=1e-6, atol=1e-6 * np.abs(roots).max())
        assert (ev.real.max() < 0) == hurwitz(char_poly(ka, kb, L, beta))


def test_a_wrong_mass_keeps_the_loop_stable_over_a_wide_range():
    # beta = model mass / true mass: +-20 % is beta 0.83 .. 1.25. Every axis of the tuned
    # and of the paper's gains, at the default L and at the ends of its range, is stable
    # from beta = 0.15 (true mass 6.7 x the model) up to beta = 100.
    for ka, kb in axis_gains(TUNED) + axis_gains(PAPER_GAINS):
        for L in (0.1, 1.0, OBSERVER_BANDWIDTH, 100.0):
            for beta in np.geomspace(0.15, 100.0, 60):
                assert hurwitz(char_poly(ka, kb, L, beta)), (ka, kb, L, beta)


# --- at the limits: no windup, a bounded estimate -----------------------------------------

def test_at_a_limit_the_estimate_bleeds_instead_of_winding_up():
    F = np.array([1.2, 0.0, 0.0])
    L = OBSERVER_BANDWIDTH
    ctrl = on()
    plant = PointMass(force=F)
    fly(ctrl, plant, 3.0)                              # converged: d_hat = F/m
    np.testing.assert_allclose(ctrl.d_hat, F / M, atol=1e-9)
    # 30 m away: the tilt limit holds for the next second; the lags, fed r = 0 from
    # d1 = d_hat = d0, give d_hat = d0 exp(-L t) (1 + L t).
    far = lambda t: hover_ref(t, (30.0, 0.0, 0.0))
    trace = []
    fly(ctrl, plant, 1.0, lambda t: far(3.0 + t),
        hook=lambda k, c, cmd: trace.append((cmd.saturated, c.d_hat[0])))
    assert all("tilt" in s for s, _ in trace)
    d0 = F[0] / M
    for k, (_, d) in enumerate(trace):
        assert d == pytest.approx(d0 * (1.0 - lags_step(L, DT * k)), rel=1e-9)
    # Back in range: the estimate returns to F/m (an integrator would have wound up).
    hold = tuple(plant.p)
    fly(ctrl, plant, 25.0, lambda t: hover_ref(4.0 + t, hold))
    np.testing.assert_allclose(ctrl.d_hat, F / M, atol=1e-6)


def test_a_saturated_start_leaves_no_trace():
    # 30 m off at rest with a wind: saturated for seconds; then converges as if fresh.
    F = np.array([0.8, -0.4, 0.0])
    plant = PointMass(force=F, position=(-30.0, 0.0, -5.0))
    ctrl = on()
    cmds = fly(ctrl, plant, 30.0)
    assert sum(bool(c.saturated) for c in cmds) > 100
    assert max(abs(d) for c in cmds for d in (c.roll, c.pitch)) <= math.radians(35) + 1e-9
    assert np.abs(plant.p).max() < 1e-6


def test_the_estimate_is_clipped_to_max_accel():
    ctrl = on(observer_max_accel=0.3)
    plant = PointMass(force=(2.0 * M, -1.0 * M, 0.5 * M))       # 2, -1, 0.5 m/s^2
    fly(ctrl, plant, 5.0)
    assert ctrl.d_hat[0] == 0.3 and ctrl.d_hat[1] == -0.3
    assert ctrl.d_hat[2] == pytest.approx(0.3)
    # The clipped part acts on the plain law: an offset of the rest, F/m - 0.3, per axis.
    ka, kb = TUNED[2], TUNED[3]
    assert plant.p[0] == pytest.approx((2.0 - 0.3) / (1 + ka * kb), rel=1e-4)


# --- memory: reset, new episodes, repeated stamps, gaps ------------------------------------

def test_reset_clears_the_estimate():
    ctrl = on()
    plant = PointMass(force=(1.0, 0.5, -0.5))
    fly(ctrl, plant, 2.0)
    assert np.abs(ctrl.d_hat).min() > 0.2
    st, ref = plant.state(), hover_ref(2.0)
    ctrl.reset()
    assert ctrl.d_hat == (0.0, 0.0, 0.0)
    assert ctrl.update(st, ref) == on().update(st, ref)   # as a fresh controller, exactly


def test_time_going_back_is_a_new_episode():
    ctrl = on()
    plant = PointMass(force=(1.0, 0.5, -0.5))
    fly(ctrl, plant, 2.0)
    fresh = on()
    st = PointMass().state()
    a = ctrl.update(st, hover_ref(0.0))
    b = fresh.update(st, hover_ref(0.0))
    assert a == b and ctrl.d_hat == (0.0, 0.0, 0.0)


def test_a_repeated_stamp_or_a_gap_holds_the_estimate():
    ctrl = on()
    plant = PointMass(force=(1.0, 0.0, 0.0))
    fly(ctrl, plant, 1.0)
    held = ctrl.d_hat
    st = plant.state()
    ctrl.update(st, hover_ref(0.99))                    # the last stamp again
    assert ctrl.d_hat == held
    moved = VehicleState(st.t, st.position, (5.0, 5.0, 5.0), st.quat)
    ctrl.update(moved, hover_ref(0.99 + 0.6))           # 0.6 s later: a gap, no derivative
    assert ctrl.d_hat == held


# --- parameters ----------------------------------------------------------------------------

@pytest.mark.parametrize("kw, name", [
    (dict(observer_bandwidth=0.0), "observer_bandwidth"),
    (dict(observer_bandwidth=-2.0), "observer_bandwidth"),
    (dict(observer_bandwidth=float("nan")), "observer_bandwidth"),
    (dict(observer_bandwidth=float("inf")), "observer_bandwidth"),
    (dict(observer_bandwidth=500.0), "observer_bandwidth"),
    (dict(observer_bandwidth="10"), "observer_bandwidth"),
    (dict(observer_bandwidth=True), "observer_bandwidth"),
    (dict(observer_max_accel=0.0), "observer_max_accel"),
    (dict(observer_max_accel=-1.0), "observer_max_accel"),
    (dict(observer_max_accel=75.0), "observer_max_accel"),
    (dict(observer_max_accel=None), "observer_max_accel"),
    (dict(disturbance_observer="yes"), "disturbance_observer"),
    (dict(disturbance_observer=1), "disturbance_observer"),
])
def test_bad_settings_are_refused_naming_the_value(kw, name):
    with pytest.raises(ValueError) as exc:
        BacksteppingController(M, G, TUNED, **kw)
    msg = str(exc.value)
    assert name in msg and repr(next(iter(kw.values()))) in msg
    # refused also with the option off: a bad value is not kept for later
    if name != "disturbance_observer":
        with pytest.raises(ValueError):
            BacksteppingController(M, G, TUNED, disturbance_observer=False, **kw)


def test_range_ends_are_accepted():
    for L in (0.1, 100.0, 3):
        for a in (0.1, 50.0, 2):
            c = on(observer_bandwidth=L, observer_max_accel=a)
            assert (c.observer.bandwidth, c.observer.max_accel) == (float(L), float(a))
            assert type(c.observer.bandwidth) is float and type(c.observer.max_accel) is float

"""quad_mpc.lpv and quad_mpc.mpc: LPV factorisation, discretisation, config checks, the QP."""
import math

import numpy as np
import pytest

from quad_mpc import lpv
from quad_mpc.config import MpcConfig
from quad_mpc.mpc import LpvMpc

IXX, IYY, IZZ, JR = 0.02, 0.031, 0.045, 1.38e-5      # Ixx != Iyy: a3 != 0
EPS = np.finfo(float).eps
# scipy's expm (scaling and squaring, Pade 13) is accurate relative to the norm of its
# result, not entry by entry, and goes through BLAS products that differ between builds:
# the 9x9 Pade solve (gamma_9) and each of its squarings (gamma_9; ||M ts|| <= 13 here, at
# most 2 squarings); zoh_structured sums <= 30 terms of series with |lam| ts^2 <= 1
# (gamma_30 of the sum of |terms|, which is the result's size). 9 + 2 * 9 + 30 < 64.
K_EXPM = 64


def expm_tol(E) -> float:
    """Absolute tolerance on an entry of a block of exp(M ts): K_EXPM eps of the block's
    size (its largest entry)."""
    return K_EXPM * EPS * np.abs(E).max()


FAST = dict(ts=0.01, horizon=10, control_horizon=5, q=(1e5,) * 3, p=(1e5,) * 3, r=(1, 1, 1),
            q_rate=(300,) * 3)


# -- LPV model --------------------------------------------------------------------------------
def test_lpv_factorisation_reproduces_nonlinear_rhs():
    rng = np.random.default_rng(40)
    for _ in range(300):
        x = rng.uniform(-3, 3, 6)
        u = rng.uniform(-1, 1, 3)
        om = rng.uniform(-500, 500)
        rho = (x[1], x[3], x[5], om)
        A, B = lpv.continuous(IXX, IYY, IZZ, JR, rho)
        got = A @ x + B @ u
        exp = lpv.nonlinear_rhs(IXX, IYY, IZZ, JR, x, u, om)
        np.testing.assert_allclose(got, exp, rtol=1e-12, atol=1e-12)
        # Independent check of the psi_ddot product term itself.
        assert exp[5] == pytest.approx((IXX - IYY) / IZZ * x[1] * x[3] + u[2] / IZZ,
                                       rel=1e-12, abs=1e-12)
        # And of the gyroscopic terms: the mixer's spins give the rotors the momentum
        # h = -Jr Omega_d e_z, so -w x h = +Jr Omega_d (q, -p, 0) (docs/model.md §2, §3).
        a1, a2 = (IYY - IZZ) / IXX, (IZZ - IXX) / IYY
        assert exp[1] == pytest.approx(a1 * x[3] * x[5] + JR / IXX * x[3] * om + u[0] / IXX,
                                       rel=1e-12, abs=1e-12)
        assert exp[3] == pytest.approx(a2 * x[1] * x[5] - JR / IYY * x[1] * om + u[1] / IYY,
                                       rel=1e-12, abs=1e-12)


def test_lpv_scheduled_entries_are_the_only_varying_ones():
    A0, B0 = lpv.continuous(IXX, IYY, IZZ, JR, (0, 0, 0, 0))
    A1, B1 = lpv.continuous(IXX, IYY, IZZ, JR, (1.3, -0.7, 2.1, 300.0))
    varying = set(zip(*np.nonzero(A1 - A0)))
    assert varying == set(lpv.SCHEDULED)
    assert np.array_equal(B0, B1)


def _zoh_reference(A, B, ts):
    """Ad = sum (A ts)^k / k!, Bd = sum A^k ts^(k+1) / (k+1)! B: both by their power series,
    independent of the matrix exponential the library uses."""
    n = A.shape[0]
    power = np.eye(n)                         # (A ts)^k / k!
    Ad = power.copy()
    term = np.eye(n) * ts                     # A^k ts^(k+1) / (k+1)!
    S = term.copy()
    for k in range(1, 40):
        power = power @ A * ts / k
        Ad += power
        term = term @ A * ts / (k + 1)
        S += term
    return Ad, S @ B


def test_zoh_matches_its_power_series():
    A, B = lpv.continuous(IXX, IYY, IZZ, JR, (2.0, -1.5, 3.0, 400.0))
    for ts in (0.1, 0.01):
        Ad, Bd = lpv.discretize(A, B, ts, "zoh")
        Ad_ref, Bd_ref = _zoh_reference(A, B, ts)
        np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-8, atol=1e-10)


def test_zoh_minus_euler_is_second_order_in_ts():
    A, B = lpv.continuous(IXX, IYY, IZZ, JR, (2.0, -1.5, 3.0, 400.0))
    diffs = []
    for ts in (0.02, 0.01, 0.005):
        Az, Bz = lpv.discretize(A, B, ts, "zoh")
        Ae, Be = lpv.discretize(A, B, ts, "euler")
        np.testing.assert_array_equal(Ae, np.eye(6) + A * ts)
        np.testing.assert_array_equal(Be, B * ts)
        dA, dB = np.abs(Az - Ae).max(), np.abs(Bz - Be).max()
        # Leading terms: A^2 ts^2 / 2 and A B ts^2 / 2.
        assert dA == pytest.approx(np.abs(A @ A).max() * ts ** 2 / 2, rel=0.1)
        assert dB == pytest.approx(np.abs(A @ B).max() * ts ** 2 / 2, rel=0.1)
        diffs.append((dA, dB))
    for (a0, b0), (a1, b1) in zip(diffs, diffs[1:]):
        assert a0 / a1 == pytest.approx(4.0, rel=0.1)
        assert b0 / b1 == pytest.approx(4.0, rel=0.1)


def test_zoh_double_integrator_analytic():
    A, B = lpv.continuous(IXX, IYY, IZZ, JR, (0.0, 0.0, 0.0, 0.0))
    ts = 0.1
    Ad, Bd = lpv.discretize(A, B, ts, "zoh")
    for axis, inertia in enumerate((IXX, IYY, IZZ)):
        i = 2 * axis
        np.testing.assert_allclose(Ad[i:i + 2, i:i + 2], [[1.0, ts], [0.0, 1.0]], rtol=0,
                                   atol=max(expm_tol(Ad), expm_tol(Bd)))
        np.testing.assert_allclose(Bd[i:i + 2, axis], [ts ** 2 / 2 / inertia, ts / inertia],
                                   rtol=1e-13)
    _, Be = lpv.discretize(A, B, ts, "euler")
    assert Be[0, 0] == 0.0 and Bd[0, 0] > 0.0


@pytest.mark.parametrize("ts", [0.01, 0.1])
def test_structured_zoh_equals_the_block_matrix_exponential(ts):
    rng = np.random.default_rng(45)
    done = 0
    for _ in range(400):
        rho = (*rng.uniform(-6, 6, 3), rng.uniform(-600, 600))
        for inertia in ((IXX, IYY, IZZ, JR), (0.022, 0.022, 0.0439, 1.38e-5)):
            got = lpv.zoh_structured(*inertia, rho, ts)
            A, B = lpv.continuous(*inertia, rho)
            if got is None:      # beyond its range it hands over to the exponential
                assert abs(A[1, 3] * A[3, 1]) * ts * ts > lpv.MU_MAX
                continue
            Ad, Bd = lpv.discretize(A, B, ts, "zoh")
            np.testing.assert_allclose(got[0], Ad, rtol=0, atol=expm_tol(Ad))
            np.testing.assert_allclose(got[1], Bd, rtol=0, atol=expm_tol(Bd))
            done += 1
    assert done > 400
    mpc = LpvMpc(MpcConfig(discretization="zoh", ts=ts, ixx=IXX, iyy=IYY, izz=IZZ))
    routes = set()
    for rho in ((0.3, -0.2, 1.0, 200.0), (500.0, 400.0, 600.0, 5000.0)):
        routes.add(lpv.zoh_structured(IXX, IYY, IZZ, mpc.cfg.rotor_inertia, rho, ts) is None)
        A, B = lpv.continuous(IXX, IYY, IZZ, mpc.cfg.rotor_inertia, rho)
        for got, exp in zip(mpc.model(rho), lpv.discretize(A, B, ts, "zoh")):
            np.testing.assert_allclose(got, exp, rtol=0, atol=expm_tol(exp))
    assert routes == {False, True}          # the structured route and the fallback


def test_discretize_rejects_unknown_method():
    A, B = lpv.continuous(IXX, IYY, IZZ, JR, (0, 0, 0, 0))
    with pytest.raises(ValueError):
        lpv.discretize(A, B, 0.1, "tustin")


# -- MpcConfig ----------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [
    dict(horizon=4, control_horizon=5), dict(q=(5.0, -1.0, 5.0)), dict(p=(-5.0, 5.0, 5.0)),
    dict(q_rate=(0.0, 0.0, -1.0)), dict(r=(10.0, 0.0, 10.0)), dict(r=(10.0, 10.0)),
    dict(q=(float("nan"), 5.0, 5.0)), dict(ts=float("nan")), dict(ts=0.0),
    dict(u_max=(1.0, float("inf"), 0.1)), dict(u_max=(1.0, 0.0, 0.1)),
    dict(discretization="rk4"), dict(horizon=0), dict(horizon=6.0),
    dict(q=(0.0,) * 3, p=(0.0,) * 3), dict(rotor_inertia=-1.0), dict(angle_max=0.0),
])
def test_config_validation_rejects(bad):
    with pytest.raises(ValueError):
        MpcConfig(**bad).validate()
    with pytest.raises(ValueError):
        LpvMpc(MpcConfig(**bad))


def test_config_defaults_are_table1_and_valid():
    c = MpcConfig()
    c.validate()
    assert (c.ts, c.horizon, c.control_horizon) == (0.1, 6, 5)
    assert c.q == c.p == (5.0, 5.0, 5.0) and c.r == (10.0, 10.0, 10.0)
    MpcConfig(horizon=5, control_horizon=5).validate()   # Nu == Np is allowed


# -- LpvMpc -------------------------------------------------------------------------------------
@pytest.mark.parametrize("cfg", [MpcConfig(), MpcConfig(**FAST),
                                 MpcConfig(discretization="zoh", u_max=(0.3, 0.2, 0.05))])
def test_torque_always_within_bounds(cfg):
    mpc = LpvMpc(cfg)
    umax = np.array(cfg.u_max)
    rng = np.random.default_rng(41)
    for _ in range(150):
        sp = rng.uniform(-1, 1, 3) * 10.0 ** rng.uniform(-3, 3)
        res = mpc.update(tuple(rng.uniform(-0.6, 0.6, 3)), tuple(rng.uniform(-3, 3, 3)),
                         tuple(sp), rng.uniform(-200, 200))
        assert res.status in ("solved", "fallback_shifted", "fallback_pd")
        assert np.all(np.isfinite(res.torque))
        assert np.all(np.abs(res.torque) <= umax), (res.torque, umax)


def _condensed_first_move(cfg, x0, xr, rho):
    """Independent closed-form solution of the unconstrained MPC problem (condensing)."""
    A, B = lpv.continuous(cfg.ixx, cfg.iyy, cfg.izz, cfg.rotor_inertia, rho)
    Ad, Bd = lpv.discretize(A, B, cfg.ts, cfg.discretization)
    N, Nu = cfg.horizon, cfg.control_horizon
    Phi = np.zeros((6 * N, 6))
    Gam = np.zeros((6 * N, 3 * Nu))
    x_blk = np.eye(6)
    u_blk = np.zeros((6, 3 * Nu))          # x_k = x_blk x0 + u_blk U
    for k in range(N):
        j = min(k, Nu - 1)
        x_blk = Ad @ x_blk
        u_blk = Ad @ u_blk
        u_blk[:, 3 * j:3 * j + 3] += Bd
        Phi[6 * k:6 * k + 6] = x_blk
        Gam[6 * k:6 * k + 6] = u_blk
    stage = [cfg.q[0], cfg.q_rate[0], cfg.q[1], cfg.q_rate[1], cfg.q[2], cfg.q_rate[2]]
    term = [cfg.p[0], cfg.q_rate[0], cfg.p[1], cfg.q_rate[1], cfg.p[2], cfg.q_rate[2]]
    W = np.diag(np.concatenate([stage] * (N - 1) + [term]))
    Rb = np.diag(np.tile(cfg.r, Nu))
    Xr = np.tile(xr, N)
    H = Gam.T @ W @ Gam + Rb
    U = np.linalg.solve(H, Gam.T @ W @ (Xr - Phi @ x0))
    X = Phi @ x0 + Gam @ U
    return U, X


@pytest.mark.parametrize("cfg, scale", [
    (MpcConfig(eps=1e-9, max_iter=200000), 1.0),
    (MpcConfig(eps=1e-9, max_iter=200000, discretization="zoh", ixx=IXX, iyy=IYY, izz=IZZ,
               horizon=8, control_horizon=3, q_rate=(1.0, 2.0, 0.5), q=(5.0, 3.0, 4.0),
               p=(20.0, 10.0, 8.0), r=(2.0, 5.0, 1.0)), 1.0),
    # The aggressive 100 Hz design needs a smaller step to keep every bound inactive.
    (MpcConfig(eps=1e-9, max_iter=200000, **FAST), 0.1),
])
def test_unconstrained_first_move_matches_condensed_solution(cfg, scale):
    euler = (0.01, -0.02, 0.3)
    rates = tuple(scale * r for r in (0.05, -0.03, 0.04))
    sp = tuple(e + scale * d for e, d in zip(euler, (0.005, 0.01, 0.01)))
    om = 80.0
    x0 = np.array([euler[0], rates[0], euler[1], rates[1], euler[2], rates[2]])
    xr = np.array([sp[0], 0.0, sp[1], 0.0, sp[2], 0.0])
    U, X = _condensed_first_move(cfg, x0, xr, (*rates, om))
    # Premise: no constraint is active at the unconstrained optimum.
    assert np.all(np.abs(U) < 0.9 * np.tile(cfg.u_max, cfg.control_horizon))
    assert np.all(np.abs(X.reshape(-1, 6)[:, [0, 2]]) < cfg.angle_max)
    res = LpvMpc(cfg).update(euler, rates, sp, om)
    assert res.status == "solved"
    np.testing.assert_allclose(res.torque, U[:3], rtol=1e-3, atol=1e-3 * np.abs(U[:3]).max())
    np.testing.assert_allclose(res.plan.ravel(), U, rtol=1e-3, atol=1e-3 * np.abs(U).max())


@pytest.mark.parametrize("condensed", [False, True])
def test_reset_gives_bit_identical_results(condensed):
    mpc = LpvMpc(MpcConfig(**FAST, condensed=condensed))
    rng = np.random.default_rng(42)
    inputs = [(tuple(rng.uniform(-0.3, 0.3, 3)), tuple(rng.uniform(-1, 1, 3)),
               tuple(rng.uniform(-0.5, 0.5, 3)), rng.uniform(-50, 50)) for _ in range(30)]

    def run():
        return [mpc.update(*a).torque for a in inputs]

    first = run()
    mpc.reset()
    second = run()
    assert first == second
    third = [LpvMpc(MpcConfig(**FAST, condensed=condensed)).update(*inputs[0]).torque]
    assert third[0] == first[0]
    if not condensed:
        # Warm starting matters without reset: the state of the solver is really reset.
        assert len(set(first)) == len(first)
    else:
        # The condensed answers are exact (closed form) or polished on OSQP's active set:
        # saturated plans repeat exactly, and the solver's history (its warm start) moves
        # no answer by more than the solver's tolerance.
        fresh = [LpvMpc(MpcConfig(**FAST)).update(*a).torque for a in inputs]
        np.testing.assert_allclose(first, fresh, rtol=0, atol=1e-5)


@pytest.mark.parametrize("eps", [1e-5, 1e-9])
def test_yaw_error_is_wrapped(eps):
    # Measured yaw -pi + 0.01 vs setpoint pi - 0.01: measured = setpoint + 0.02 (mod 2 pi),
    # i.e. 0.02 rad past the setpoint in the +psi direction. The short way back is to turn
    # in -psi: U4 < 0, and as small as for a plain 0.02 rad error (not a 2 pi - 0.02 one).
    cfg = MpcConfig(eps=eps, max_iter=200000)
    u4 = LpvMpc(cfg).update((0.0, 0.0, -math.pi + 0.01), (0, 0, 0),
                            (0.0, 0.0, math.pi - 0.01)).torque[2]
    u4_ref = LpvMpc(cfg).update((0.0, 0.0, 0.02), (0, 0, 0), (0.0, 0.0, 0.0)).torque[2]
    u4_mirror = LpvMpc(cfg).update((0.0, 0.0, math.pi - 0.01), (0, 0, 0),
                                   (0.0, 0.0, -math.pi + 0.01)).torque[2]
    assert u4 < 0.0 < u4_mirror
    assert abs(u4) < 0.25 * cfg.u_max[2]     # a 2 pi - 0.02 error would saturate
    assert u4_ref < 0.0
    if eps <= 1e-9:
        assert u4 == pytest.approx(u4_ref, rel=1e-6)
        assert u4_mirror == pytest.approx(-u4_ref, rel=1e-6)


@pytest.mark.parametrize("cfg, scale", [
    (MpcConfig(eps=1e-9, max_iter=200000, condensed=False), 1.0),
    (MpcConfig(eps=1e-9, max_iter=200000, condensed=False, **FAST), 0.1),
])
def test_sparse_qp_first_move_matches_condensed_solution(cfg, scale):
    """The sparse QP (path 3, the only one with condensed=False) is optimal too."""
    test_unconstrained_first_move_matches_condensed_solution(cfg, scale)


def _random_inputs(rng, n, rate=1.0):
    """(euler, rates, setpoint, Omega_d): setpoints from a hair to ~0.6 rad off, so some steps
    leave every bound inactive and others saturate."""
    out = []
    for _ in range(n):
        euler = rng.uniform(-0.4, 0.4, 3)
        size = 10.0 ** rng.uniform(-4.0, -0.2)
        rates = rate * size * rng.uniform(-1, 1, 3)
        out.append((tuple(euler), tuple(rates), tuple(euler + size * rng.uniform(-1, 1, 3)),
                    rng.uniform(-200, 200)))
    return out


@pytest.mark.parametrize("base", [dict(FAST), {}], ids=["tuned-100Hz", "table1"])
def test_condensed_paths_give_the_sparse_qp_solution(base):
    """Paths 1 (closed form) and 2 (condensed OSQP) answer what the sparse QP answers."""
    cfg = dict(base, eps=1e-9, max_iter=200000)
    fast, sparse_qp = LpvMpc(MpcConfig(**cfg)), LpvMpc(MpcConfig(**cfg, condensed=False))
    seen = set()
    for a in _random_inputs(np.random.default_rng(43), 200):
        r1, r2 = fast.update(*a), sparse_qp.update(*a)
        assert r1.status == r2.status == "solved" and r2.solver == "osqp"
        seen.add(r1.solver)
        umax = np.asarray(MpcConfig(**cfg).u_max)
        np.testing.assert_allclose(r1.plan, r2.plan, rtol=0, atol=1e-5 * umax.max())
        assert np.all(np.abs(r1.plan) <= umax)
    assert {"closed_form", "osqp_condensed"} <= seen     # both paths were exercised


def test_active_angle_bound_goes_to_the_sparse_qp_with_slacks():
    """A roll setpoint beyond angle_max: the slack QP (path 3) answers, as without condensing."""
    cfg = dict(FAST, eps=1e-9, max_iter=200000, angle_max=0.1)
    fast, sparse_qp = LpvMpc(MpcConfig(**cfg)), LpvMpc(MpcConfig(**cfg, condensed=False))
    a = ((0.09, 0.0, 0.0), (0.5, 0.0, 0.0), (0.3, 0.0, 0.0), 0.0)
    r1, r2 = fast.update(*a), sparse_qp.update(*a)
    assert r1.solver == "osqp" and r1.status == "solved"
    np.testing.assert_allclose(r1.plan, r2.plan, rtol=0, atol=1e-6)


def test_condensed_answers_are_unchanged_by_reset_and_deterministic():
    mpc = LpvMpc(MpcConfig(**FAST))
    inputs = _random_inputs(np.random.default_rng(44), 60)
    first = [mpc.update(*a) for a in inputs]
    mpc.reset()
    second = [mpc.update(*a) for a in inputs]
    assert [r.torque for r in first] == [r.torque for r in second]
    assert {r.solver for r in first} >= {"closed_form", "osqp_condensed"}

"""Attitude loop: linear-parameter-varying MPC (section 3.3, eqs. 34-40) on OSQP.

Per step: freeze rho = (phi_dot, theta_dot, psi_dot, Omega_d) at the measurement, build
(A_d, B_d) (:mod:`quad_mpc.lpv`), and solve

    min  sum_{i=1}^{Np-1} (x_i - x_r)' Q (x_i - x_r) + (x_Np - x_r)' P (x_Np - x_r)
         + sum_{j=0}^{Nu-1} u_j' R u_j + w_s |s|^2 + w_s1 sum(s)                   (eq. 37)
    s.t. x_0 = x(k), x_{i+1} = A_d x_i + B_d u_min(i, Nu-1)   (hold the last move)    (eq. 35)
         u_min <= u_j <= u_max                                                     (eq. 38)
         -angle_max - s <= phi_i, theta_i <= angle_max + s, s >= 0   (softened: always feasible)

x_r = (phi_d, 0, theta_d, 0, psi_d, 0). The paper's Q, P weigh the angle errors only; the
rate weights ``q_rate`` (0 in the paper preset) add damping terms on the rates. Only u_0
is applied (eq. 40). The QP is sparse (states and inputs both decision variables), set up
once; each step updates A's values inside a fixed sparsity pattern (every entry of A_d and
B_d is structural, so nothing the scheduling makes nonzero is ever missing), the bounds
and the linear cost, then solves warm-started from the previous solution.

Most steps are answered from the condensed problem instead (``condensed``, on by default):
with x_i = A_d^i x_0 + sum_j G_ij u_j the cost is 1/2 U' H U + g' U over the 3 Nu inputs
alone. Its solution is the QP's whenever no angle bound is active: then (U, s = 0) is
feasible for the QP and optimal for a relaxation of it, hence optimal (and unique: the cost
is strictly convex in U). So each step tries, in order:

  1. the unconstrained minimiser U = -H^-1 g (one Cholesky solve, exact, no solver): taken
     if it meets |u_j| <= u_max and |phi_i|, |theta_i| <= angle_max;
  2. else OSQP on the condensed QP with the input box only (3 Nu variables, set up once,
     per step an update of H's values in its fixed dense pattern and of g, warm-started):
     taken if its solution meets the angle bounds;
  3. else the sparse QP above with the slacks.

On the tuned 100 Hz helix about 90 % of the steps of the first 20 s (and all but the
start-up transient after that) take path 1 and the rest path 2. ``MpcResult.solver`` names
the path; ``condensed = False`` sends every step to the sparse QP.

If OSQP does not return a solution, the controller answers with a fallback: the previous
plan shifted by one step if there is one, else a saturated PD law towards the setpoint. The
status names which, and the failure is counted; it never raises.

The problem against eqs. (35)-(40) as printed: docs/model.md §8.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import osqp
from scipy import sparse
from scipy.linalg.lapack import dposv

from quad_mpc import lpv
from quad_mpc.config import MpcConfig
from quad_core.rotation import wrap_angle

NX, NU = lpv.NX, lpv.NU


@dataclass
class MpcResult:
    torque: tuple            # (U2, U3, U4) N m, to apply now
    status: str              # "solved", "fallback_shifted", "fallback_pd"
    iterations: int = 0      # OSQP iterations (0 when solved in closed form)
    plan: np.ndarray = field(default=None, repr=False)  # (Nu, 3) planned inputs
    solver: str = "osqp"     # path: "closed_form", "osqp_condensed" or "osqp" (sparse QP)


class LpvMpc:
    """The attitude-loop block of Figure 2: (attitude, rates, setpoint, Omega_d) -> U2..U4."""

    def __init__(self, config: MpcConfig | None = None):
        self.failures = 0
        self.configure(config or MpcConfig())

    def configure(self, config: MpcConfig) -> None:
        """(Re)build the QP for a new configuration; raises ValueError if it is invalid."""
        config.validate()
        self.cfg = config
        self._build()

    # -- QP layout ---------------------------------------------------------------------
    def _build(self) -> None:
        c = self.cfg
        N, Nu = c.horizon, c.control_horizon
        self.N, self.Nu = N, Nu
        nx_tot = NX * (N + 1)
        self.ix = lambda k: k * NX                      # offset of x_k
        self.iu = lambda j: nx_tot + j * NU             # offset of u_j
        n_s = 2 * N
        self.i_s = nx_tot + NU * Nu
        nz = self.i_s + n_s
        self.nz = nz

        # Cost: 1/2 z' H z + g' z.
        w_stage = np.array([c.q[0], c.q_rate[0], c.q[1], c.q_rate[1], c.q[2], c.q_rate[2]])
        w_term = np.array([c.p[0], c.q_rate[0], c.p[1], c.q_rate[1], c.p[2], c.q_rate[2]])
        diag = np.zeros(nz)
        for k in range(1, N + 1):
            diag[self.ix(k):self.ix(k) + NX] = 2.0 * (w_term if k == N else w_stage)
        for j in range(Nu):
            diag[self.iu(j):self.iu(j) + NU] = 2.0 * np.asarray(c.r)
        diag[self.i_s:] = 2.0 * c.slack_weight
        # OSQP needs every variable in P's pattern to keep its structure fixed; a zero
        # weight is fine as an explicit entry.
        self.H = sparse.diags(diag, format="csc")
        self.w_x = np.zeros(nz)                     # linear cost weights for x_r
        for k in range(1, N + 1):
            self.w_x[self.ix(k):self.ix(k) + NX] = -(w_term if k == N else w_stage) * 2.0
        self.g = np.zeros(nz)
        self.g[self.i_s:] = c.slack_weight          # linear slack penalty (exact penalty)

        # Constraints, as COO triplets with a tag per entry so A_d/B_d values can be found.
        rows, cols, vals = [], [], []
        self._ad_slots = []   # per k: list of coo indices for A_d (row-major 6x6)
        self._bd_slots = []   # per k: list of coo indices for B_d (row-major 6x3)

        def add(r, col, v):
            rows.append(r)
            cols.append(col)
            vals.append(v)
            return len(vals) - 1

        r = 0
        for i in range(NX):                         # x_0 = x(k)
            add(r + i, self.ix(0) + i, 1.0)
        r += NX
        for k in range(N):                          # x_{k+1} - A_d x_k - B_d u = 0
            j = min(k, Nu - 1)
            for i in range(NX):
                add(r + i, self.ix(k + 1) + i, 1.0)
            self._ad_slots.append([add(r + a, self.ix(k) + b, 0.0)
                                   for a in range(NX) for b in range(NX)])
            self._bd_slots.append([add(r + a, self.iu(j) + b, 0.0)
                                   for a in range(NX) for b in range(NU)])
            r += NX
        self.n_eq = r
        for j in range(Nu):                         # input bounds
            for b in range(NU):
                add(r, self.iu(j) + b, 1.0)
                r += 1
        for k in range(1, N + 1):                   # soft angle bounds (roll, pitch)
            for a, state_i in enumerate((0, 2)):
                s_col = self.i_s + 2 * (k - 1) + a
                add(r, self.ix(k) + state_i, 1.0)
                add(r, s_col, -1.0)                 # angle - s <= angle_max
                r += 1
                add(r, self.ix(k) + state_i, 1.0)
                add(r, s_col, 1.0)                  # angle + s >= -angle_max
                r += 1
        for i in range(n_s):                        # s >= 0
            add(r, self.i_s + i, 1.0)
            r += 1
        m = r
        # Tag entries with their COO index to find their place in CSC order after conversion.
        tags = np.arange(1, len(vals) + 1, dtype=float)
        A_tag = sparse.csc_matrix((tags, (rows, cols)), shape=(m, nz))
        A_tag.sort_indices()
        order = A_tag.data.astype(int) - 1          # csc position -> coo index
        self._coo_vals = np.array(vals)
        pos_of = np.empty_like(order)
        pos_of[order] = np.arange(order.size)       # coo index -> csc position
        self._order = order
        self._ad_pos = pos_of[np.array(self._ad_slots)]    # (N, 36)
        self._bd_pos = pos_of[np.array(self._bd_slots)]    # (N, 18)
        self.A = sparse.csc_matrix((self._coo_vals[order], A_tag.indices.copy(),
                                    A_tag.indptr.copy()), shape=(m, nz))
        self._ax = self.A.data.copy()

        inf = np.inf
        self.l = np.zeros(m)
        self.u = np.zeros(m)
        rr = self.n_eq
        umax = np.tile(np.asarray(c.u_max), Nu)
        self.l[rr:rr + NU * Nu] = -umax
        self.u[rr:rr + NU * Nu] = umax
        rr += NU * Nu
        for _ in range(2 * N):
            self.l[rr], self.u[rr] = -inf, c.angle_max
            self.l[rr + 1], self.u[rr + 1] = -c.angle_max, inf
            rr += 2
        self.l[rr:] = 0.0
        self.u[rr:] = inf
        self._build_condensed(w_stage, w_term)
        self.reset()

    def _build_condensed(self, w_stage, w_term) -> None:
        """Tables and buffers of the condensed problem (paths 1 and 2).

        With P_m = A_d^m B_d and u_j held from j = Nu-1 on, x_k (k = 1..N) is
        A_d^k x_0 + sum_j G_kj u_j, where G_kj = P_(k-1-j) for j < Nu-1 (0 if k-1 < j) and
        G_k,Nu-1 = P_0 + ... + P_(k-Nu): every block is a 0/1 combination of the P_m, the
        rows of ``_sel``."""
        c = self.cfg
        N, Nu = self.N, self.Nu
        sel = np.zeros((N * Nu, N))
        for k in range(1, N + 1):
            for j in range(Nu - 1):
                if k - 1 >= j:
                    sel[(k - 1) * Nu + j, k - 1 - j] = 1.0
            sel[(k - 1) * Nu + Nu - 1, :max(0, k - Nu + 1)] = 1.0
        self._sel = sel
        n = NU * Nu
        self._cw = np.concatenate([w_stage] * (N - 1) + [w_term])     # weights on x_1..x_N
        self._r_u = np.tile(np.asarray(c.r, dtype=float), Nu)
        self._umax_u = np.tile(np.asarray(c.u_max, dtype=float), Nu)
        self._R = np.diag(self._r_u)
        self._C = np.empty((N, NX, NU + 1))       # A_d^m [B_d, A_d x_0], m = 0..N-1
        # Path 2: H's upper triangle as a dense CSC pattern (column by column), so every
        # entry the scheduling can make nonzero is structural; values go in by _triu.
        cols = np.repeat(np.arange(n), np.arange(1, n + 1))
        rows = np.concatenate([np.arange(j + 1) for j in range(n)])
        self._triu = rows * n + cols
        self._box_pattern = (rows, np.concatenate(([0], np.cumsum(np.arange(1, n + 1)))))
        # Set up (and scaled) once on the model at rest, a representative H.
        Ad, Bd = self.model((0.0, 0.0, 0.0, 0.0))
        _, _, H0, _ = self._condense(Ad, Bd, np.zeros(NX), np.zeros(NX))
        self._box_H0 = H0.ravel()[self._triu]

    def reset(self) -> None:
        """Forget the warm start and the last plan (a new episode starts from scratch)."""
        self.solver = osqp.OSQP()
        # A private copy: OSQP's Python wrapper keeps the matrix it is given and rebinds its
        # .data to every Ax passed to update(), which would make the next reset() set up (and
        # scale) the solver from the last scheduled model instead of this fixed template.
        self.solver.setup(P=sparse.triu(self.H, format="csc"), q=self.g.copy(),
                          A=self.A.copy(),
                          l=self.l, u=self.u, eps_abs=self.cfg.eps, eps_rel=self.cfg.eps,
                          max_iter=self.cfg.max_iter, polishing=False, verbose=False,
                          warm_starting=True, check_termination=10)
        n = NU * self.Nu
        self.box = osqp.OSQP()
        self.box.setup(P=sparse.csc_matrix((self._box_H0.copy(), *self._box_pattern),
                                           shape=(n, n)),
                       q=np.zeros(n), A=sparse.identity(n, format="csc"),
                       l=-self._umax_u, u=self._umax_u.copy(), eps_abs=self.cfg.eps,
                       eps_rel=self.cfg.eps, max_iter=self.cfg.max_iter,
                       # Polished: the exact optimum on the active set OSQP found, so this
                       # path and the closed form agree (to ~1e-12) where a bound just
                       # becomes active; without it the answer would jump by ~eps there.
                       polishing=True, polish_refine_iter=3,
                       verbose=False, warm_starting=True, check_termination=10)
        self._plan = None
        self._plan_age = 0

    # -- per step ------------------------------------------------------------------------
    def model(self, rho) -> tuple:
        """(A_d, B_d) at scheduling point rho = (phi_dot, theta_dot, psi_dot, Omega_d)."""
        c = self.cfg
        if c.discretization == "zoh":
            # The same exact ZOH from the model's structure (no expm), where it applies.
            ab = lpv.zoh_structured(c.ixx, c.iyy, c.izz, c.rotor_inertia, rho, c.ts)
            if ab is not None:
                return ab
        A, B = lpv.continuous(c.ixx, c.iyy, c.izz, c.rotor_inertia, rho)
        return lpv.discretize(A, B, c.ts, c.discretization)

    def torque(self, t: float, state, setpoint, omega_d: float = 0.0) -> tuple:
        """The attitude loop's step on the graph's inputs (quad_core.loop_nodes): the
        measured state (a quad_core.types.VehicleState), the setpoint (roll, pitch, yaw)
        and Omega_d of eq. (11); t is not used."""
        e = state.euler()
        res = self.update(e, state.euler_rates(e), setpoint, omega_d)
        self.last_status = res.status
        return res.torque

    @property
    def failure_reason(self) -> str:
        """Why the last answer counted in ``failures`` was a fallback (for /diagnostics)."""
        return f"OSQP did not solve: {getattr(self, 'last_status', 'unknown')}"

    def update(self, euler, euler_rates, setpoint, om_d: float = 0.0) -> MpcResult:
        """One receding-horizon step.

        euler: (phi, theta, psi) rad; euler_rates: rad/s; setpoint: (phi_d, theta_d, psi_d)
        rad; om_d: Omega_d rad/s. Returns the torque to apply now and the solve's status.
        """
        phi, theta, psi = euler
        # Yaw error wrapped to (-pi, pi]: predict psi in the setpoint's branch.
        psi = setpoint[2] + wrap_angle(psi - setpoint[2])
        x0 = np.array([phi, euler_rates[0], theta, euler_rates[1], psi, euler_rates[2]])
        Ad, Bd = self.model((euler_rates[0], euler_rates[1], euler_rates[2], om_d))
        xr = np.array([setpoint[0], 0.0, setpoint[1], 0.0, setpoint[2], 0.0])
        if self.cfg.condensed:
            res = self._solve_condensed(Ad, Bd, x0, xr)
            if res is not None:
                self._plan, self._plan_age = res.plan, 0
                return res
        ax = self._ax
        ax[self._ad_pos] = -Ad.ravel()
        ax[self._bd_pos] = -Bd.ravel()
        q = self.g.copy()
        nxt = NX * (self.N + 1)
        q[:nxt] = self.w_x[:nxt] * np.tile(xr, self.N + 1)
        self.l[:NX] = x0
        self.u[:NX] = x0
        self.solver.update(Ax=ax, q=q, l=self.l, u=self.u)
        res = self.solver.solve(raise_error=False)
        status = res.info.status
        if status in ("solved", "solved inaccurate") and res.x is not None \
                and np.all(np.isfinite(res.x)):
            plan = res.x[self.iu(0):self.iu(0) + NU * self.Nu].reshape(self.Nu, NU)
            # OSQP meets the bounds only to its tolerance (~eps); eq. (38) must hold exactly.
            umax = np.asarray(self.cfg.u_max)
            plan = np.clip(plan, -umax, umax)
            self._plan, self._plan_age = plan, 0
            return MpcResult(tuple(plan[0].tolist()), "solved", res.info.iter, plan)
        return self._fallback(x0, xr, res.info.iter)

    def _condense(self, Ad, Bd, x0, xr) -> tuple:
        """(G, free response - reference, H, g) of the condensed problem: x_1..x_N stacked
        are free + G U, and the cost (37) without slacks is U' H U + 2 g' U + const."""
        N, Nu = self.N, self.Nu
        C = self._C
        C[0, :, :NU] = Bd
        np.matmul(Ad, x0, out=C[0, :, NU])
        # C[m] = A_d^m C[0] by doubling: C[n:2n] = A_d^n C[0:n] (log2 N batched products).
        n, An = 1, Ad
        while n < N:
            k = min(n, N - n)
            np.matmul(An, C[0:k], out=C[n:n + k])
            n += k
            if n < N:
                An = An @ An
        G = (self._sel @ C[:, :, :NU].reshape(N, NX * NU)).reshape(
            N, Nu, NX, NU).transpose(0, 2, 1, 3).reshape(NX * N, NU * Nu)
        err = (C[:, :, NU] - xr).reshape(-1)
        GtW = G.T * self._cw
        H = GtW @ G + self._R
        return G, err, H, GtW @ err

    def _angles_ok(self, G, U) -> bool:
        """|phi_k|, |theta_k| <= angle_max for k = 1..N along the plan U."""
        ang = self._C[:, 0:3:2, NU] + (G @ U).reshape(self.N, NX)[:, 0:3:2]
        return bool(np.abs(ang).max() <= self.cfg.angle_max)

    def _solve_condensed(self, Ad, Bd, x0, xr):
        """Paths 1 and 2 of the module docstring: an MpcResult, or None for path 3."""
        G, _, H, g = self._condense(Ad, Bd, x0, xr)
        _, U, info = dposv(H, g)                  # Cholesky solve of H U = g
        if info == 0:
            U = -U
            # NaN fails every comparison, so a non-finite U never passes.
            if (np.abs(U) - self._umax_u).max() <= 0.0:
                if not self._angles_ok(G, U):
                    return None      # the box QP's answer would be this U: path 3
                plan = U.reshape(self.Nu, NU)
                return MpcResult(tuple(plan[0].tolist()), "solved", 0, plan, "closed_form")
        self.box.update(Px=H.ravel()[self._triu], q=g)
        res = self.box.solve(raise_error=False)
        if res.info.status in ("solved", "solved inaccurate") and res.x is not None \
                and np.all(np.isfinite(res.x)):
            U = np.clip(res.x, -self._umax_u, self._umax_u)   # OSQP meets them to ~eps
            if self._angles_ok(G, U):
                plan = U.reshape(self.Nu, NU)
                return MpcResult(tuple(plan[0].tolist()), "solved", res.info.iter, plan,
                                 "osqp_condensed")
        return None

    def _fallback(self, x0, xr, iters) -> MpcResult:
        self.failures += 1
        c = self.cfg
        if self._plan is not None and self._plan_age + 1 < self.Nu:
            self._plan_age += 1
            u = self._plan[self._plan_age]
            return MpcResult(tuple(u.tolist()), "fallback_shifted", iters, self._plan)
        # Saturated PD on each axis, critically damped. Its bandwidth must keep up with the
        # position loop (4 rad/s lets the tuned 100 Hz stack drift metres away while every
        # solve fails; 20 rad/s holds it to 1e-8 m, tested) yet stay well inside the
        # sample rate: wn ts <= 0.4, so 4 rad/s at the paper's ts = 0.1 s.
        inertia = (c.ixx, c.iyy, c.izz)
        wn = min(20.0, 0.4 / c.ts)
        u = []
        for a in range(3):
            e = xr[2 * a] - x0[2 * a]
            de = -x0[2 * a + 1]
            t = inertia[a] * (wn * wn * e + 2.0 * wn * de)
            u.append(max(-c.u_max[a], min(c.u_max[a], t)))
        return MpcResult(tuple(u), "fallback_pd", iters, None)

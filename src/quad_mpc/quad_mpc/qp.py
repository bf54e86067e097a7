"""The sparse QP of the LPV-MPC (path 3 of :mod:`quad_mpc.mpc`): states, inputs and the
angle bounds' slacks are all decision variables.

    z = (x_0 .. x_Np, u_0 .. u_(Nu-1), s_1 .. s_2Np)

The matrices are built once per configuration: the cost (:meth:`SparseQp._cost`), the
constraint matrix (:meth:`SparseQp._constraints`: the initial state, the prediction
x_(k+1) = A_d x_k + B_d u_min(k, Nu-1), the input box, the soft angle bounds, s >= 0) and
its bounds (:meth:`SparseQp._bounds`). Each step then writes A_d and B_d into their fixed
places of the CSC values (every entry of them is structural), the reference into the
linear cost and x(k) into the bounds, and solves warm-started.
"""
from __future__ import annotations

import numpy as np
import osqp
from scipy import sparse

from quad_mpc.lpv import NU, NX


def osqp_solver(cfg, polishing: bool, **problem) -> osqp.OSQP:
    """An OSQP solver set up on ``problem`` (P, q, A, l, u) with the configuration's
    tolerance and iteration budget, warm-started from one solve to the next; ``polishing``
    (and ``polish_refine_iter`` in ``problem``) as the caller needs."""
    solver = osqp.OSQP()
    solver.setup(**problem, eps_abs=cfg.eps, eps_rel=cfg.eps, max_iter=cfg.max_iter,
                 polishing=polishing, verbose=False, warm_starting=True,
                 check_termination=10)
    return solver


def solved(res) -> bool:
    """True when OSQP's result ``res`` is a solution (accurate or not) with finite values."""
    return res.info.status in ("solved", "solved inaccurate") and res.x is not None \
        and bool(np.all(np.isfinite(res.x)))


class _Triplets:
    """A sparse matrix's entries in the order they are added (COO)."""

    def __init__(self):
        self.rows, self.cols, self.vals = [], [], []

    def add(self, r: int, col: int, v: float) -> int:
        """Add the entry (r, col) = v; returns its index in the order of addition."""
        self.rows.append(r)
        self.cols.append(col)
        self.vals.append(v)
        return len(self.vals) - 1


class SparseQp:
    """1/2 z' H z + g' z subject to l <= A z <= u, for the horizons and weights of ``cfg``
    (a quad_mpc.config.MpcConfig); ``w_stage``, ``w_term``: the state weights of the stage
    and terminal costs (quad_mpc.mpc.state_weights)."""

    def __init__(self, cfg, w_stage, w_term):
        self.cfg = cfg
        self.N, self.Nu = cfg.horizon, cfg.control_horizon
        self._layout()
        self._cost(w_stage, w_term)
        self._constraints()
        self._bounds()

    # -- layout of z -----------------------------------------------------------------------
    def _layout(self) -> None:
        self.nx_tot = NX * (self.N + 1)
        self.i_s = self.nx_tot + NU * self.Nu            # offset of the slacks
        self.nz = self.i_s + 2 * self.N

    def ix(self, k: int) -> int:
        """Offset of x_k in z."""
        return k * NX

    def iu(self, j: int) -> int:
        """Offset of u_j in z."""
        return self.nx_tot + j * NU

    # -- cost ------------------------------------------------------------------------------
    def _cost(self, w_stage, w_term) -> None:
        """H (diagonal), the slacks' linear penalty g, and w_x: the linear cost per unit of
        the reference x_r (the step's q is w_x * x_r on the states)."""
        c, N, nz = self.cfg, self.N, self.nz
        diag = np.zeros(nz)
        for k in range(1, N + 1):
            diag[self.ix(k):self.ix(k) + NX] = 2.0 * (w_term if k == N else w_stage)
        for j in range(self.Nu):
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

    # -- constraints -----------------------------------------------------------------------
    def _constraints(self) -> None:
        """The constraint matrix A, row block by row block; n_eq: its equality rows."""
        t = _Triplets()
        r = self._initial_state_rows(t, 0)
        r = self._prediction_rows(t, r)
        self.n_eq = r
        r = self._input_rows(t, r)
        r = self._angle_rows(t, r)
        r = self._slack_rows(t, r)
        self._to_csc(t, r)

    def _initial_state_rows(self, t: _Triplets, r: int) -> int:
        """x_0 = x(k)."""
        for i in range(NX):
            t.add(r + i, self.ix(0) + i, 1.0)
        return r + NX

    def _prediction_rows(self, t: _Triplets, r: int) -> int:
        """x_(k+1) - A_d x_k - B_d u_min(k, Nu-1) = 0, with A_d and B_d as explicit zeros
        whose entries' indices (row-major 6x6 and 6x3 per k) are kept to fill them in."""
        self._ad_slots = []
        self._bd_slots = []
        for k in range(self.N):
            j = min(k, self.Nu - 1)
            for i in range(NX):
                t.add(r + i, self.ix(k + 1) + i, 1.0)
            self._ad_slots.append([t.add(r + a, self.ix(k) + b, 0.0)
                                   for a in range(NX) for b in range(NX)])
            self._bd_slots.append([t.add(r + a, self.iu(j) + b, 0.0)
                                   for a in range(NX) for b in range(NU)])
            r += NX
        return r

    def _input_rows(self, t: _Triplets, r: int) -> int:
        """u_min <= u_j <= u_max, one row per component."""
        for j in range(self.Nu):
            for b in range(NU):
                t.add(r, self.iu(j) + b, 1.0)
                r += 1
        return r

    def _angle_rows(self, t: _Triplets, r: int) -> int:
        """The soft roll and pitch bounds of x_1..x_Np, two rows per angle."""
        for k in range(1, self.N + 1):
            for a, state_i in enumerate((0, 2)):
                s_col = self.i_s + 2 * (k - 1) + a
                t.add(r, self.ix(k) + state_i, 1.0)
                t.add(r, s_col, -1.0)               # angle - s <= angle_max
                r += 1
                t.add(r, self.ix(k) + state_i, 1.0)
                t.add(r, s_col, 1.0)                # angle + s >= -angle_max
                r += 1
        return r

    def _slack_rows(self, t: _Triplets, r: int) -> int:
        """s >= 0."""
        for i in range(2 * self.N):
            t.add(r, self.i_s + i, 1.0)
            r += 1
        return r

    def _to_csc(self, t: _Triplets, m: int) -> None:
        """A in CSC form, and where A_d's and B_d's entries stand in its values."""
        # Tag entries with their COO index to find their place in CSC order after conversion.
        tags = np.arange(1, len(t.vals) + 1, dtype=float)
        A_tag = sparse.csc_matrix((tags, (t.rows, t.cols)), shape=(m, self.nz))
        A_tag.sort_indices()
        order = A_tag.data.astype(int) - 1          # csc position -> coo index
        coo_vals = np.array(t.vals)
        pos_of = np.empty_like(order)
        pos_of[order] = np.arange(order.size)       # coo index -> csc position
        self._ad_pos = pos_of[np.array(self._ad_slots)]    # (N, 36)
        self._bd_pos = pos_of[np.array(self._bd_slots)]    # (N, 18)
        self.A = sparse.csc_matrix((coo_vals[order], A_tag.indices.copy(),
                                    A_tag.indptr.copy()), shape=(m, self.nz))
        self._ax = self.A.data.copy()

    def _bounds(self) -> None:
        """l and u of every row; the initial state's are set by each step."""
        c, N, Nu = self.cfg, self.N, self.Nu
        inf = np.inf
        m = self.A.shape[0]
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

    # -- solver ----------------------------------------------------------------------------
    def reset(self) -> None:
        """A new solver, without warm start."""
        # A private copy: OSQP's Python wrapper keeps the matrix it is given and rebinds its
        # .data to every Ax passed to update(), which would make the next reset() set up (and
        # scale) the solver from the last scheduled model instead of this fixed template.
        self.solver = osqp_solver(self.cfg, False, P=sparse.triu(self.H, format="csc"),
                                  q=self.g.copy(), A=self.A.copy(), l=self.l, u=self.u)

    def solve(self, Ad, Bd, x0, xr) -> tuple:
        """(plan, iterations) of one step at the model (Ad, Bd), from x0 towards xr: the
        (Nu, 3) inputs within their bounds, or None when OSQP gave no solution."""
        ax = self._ax
        ax[self._ad_pos] = -Ad.ravel()
        ax[self._bd_pos] = -Bd.ravel()
        q = self.g.copy()
        nxt = self.nx_tot
        q[:nxt] = self.w_x[:nxt] * np.tile(xr, self.N + 1)
        self.l[:NX] = x0
        self.u[:NX] = x0
        self.solver.update(Ax=ax, q=q, l=self.l, u=self.u)
        res = self.solver.solve(raise_error=False)
        if not solved(res):
            return None, res.info.iter
        plan = res.x[self.iu(0):self.iu(0) + NU * self.Nu].reshape(self.Nu, NU)
        # OSQP meets the bounds only to its tolerance (~eps); eq. (38) must hold exactly.
        umax = np.asarray(self.cfg.u_max)
        return np.clip(plan, -umax, umax), res.info.iter

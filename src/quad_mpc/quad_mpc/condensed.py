"""The condensed problem of the LPV-MPC (paths 1 and 2 of :mod:`quad_mpc.mpc`).

With P_m = A_d^m B_d and u_j held from j = Nu-1 on, x_k (k = 1..N) is
A_d^k x_0 + sum_j G_kj u_j, where G_kj = P_(k-1-j) for j < Nu-1 (0 if k-1 < j) and
G_k,Nu-1 = P_0 + ... + P_(k-Nu): every block is a 0/1 combination of the P_m (the rows of
:func:`selection`). The cost (37) without slacks is then U' H U + 2 g' U + const over the
3 Nu inputs alone, H = G' W G + R.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.linalg.lapack import dposv

from quad_mpc.lpv import NU, NX
from quad_mpc.qp import osqp_solver, solved


def selection(N: int, Nu: int) -> np.ndarray:
    """(N Nu, N): row (k-1) Nu + j picks the P_m that sum to G_kj."""
    sel = np.zeros((N * Nu, N))
    for k in range(1, N + 1):
        for j in range(Nu - 1):
            if k - 1 >= j:
                sel[(k - 1) * Nu + j, k - 1 - j] = 1.0
        sel[(k - 1) * Nu + Nu - 1, :max(0, k - Nu + 1)] = 1.0
    return sel


def upper_triangle_pattern(n: int) -> tuple:
    """(rows, cols) of the upper triangle of an n x n matrix, column by column (CSC order)."""
    cols = np.repeat(np.arange(n), np.arange(1, n + 1))
    rows = np.concatenate([np.arange(j + 1) for j in range(n)])
    return rows, cols


class CondensedQp:
    """The condensed problem of ``cfg`` (a quad_mpc.config.MpcConfig): its tables, its
    buffers and the input-box QP of path 2. ``w_stage``, ``w_term``: the state weights
    (quad_mpc.mpc.state_weights); ``Ad0``, ``Bd0``: the model at rest, on which the box QP
    is set up (and scaled) once, a representative H."""

    def __init__(self, cfg, w_stage, w_term, Ad0, Bd0):
        self.cfg = cfg
        N, Nu = self.N, self.Nu = cfg.horizon, cfg.control_horizon
        self._sel = selection(N, Nu)
        n = NU * Nu
        self._cw = np.concatenate([w_stage] * (N - 1) + [w_term])     # weights on x_1..x_N
        self._r_u = np.tile(np.asarray(cfg.r, dtype=float), Nu)
        self.umax = np.tile(np.asarray(cfg.u_max, dtype=float), Nu)
        self._R = np.diag(self._r_u)
        self._C = np.empty((N, NX, NU + 1))       # A_d^m [B_d, A_d x_0], m = 0..N-1
        # Path 2: H's upper triangle as a dense CSC pattern (column by column), so every
        # entry the scheduling can make nonzero is structural; values go in by _triu.
        rows, cols = upper_triangle_pattern(n)
        self._triu = rows * n + cols
        self._box_pattern = (rows, np.concatenate(([0], np.cumsum(np.arange(1, n + 1)))))
        _, _, H0, _ = self.condense(Ad0, Bd0, np.zeros(NX), np.zeros(NX))
        self._box_H0 = H0.ravel()[self._triu]

    def reset(self) -> None:
        """A new box QP solver, without warm start."""
        n = NU * self.Nu
        self.box = osqp_solver(
            self.cfg, True,
            P=sparse.csc_matrix((self._box_H0.copy(), *self._box_pattern), shape=(n, n)),
            q=np.zeros(n), A=sparse.identity(n, format="csc"),
            l=-self.umax, u=self.umax.copy(),
            # Polished: the exact optimum on the active set OSQP found, so this path and the
            # closed form agree (to ~1e-12) where a bound just becomes active; without it
            # the answer would jump by ~eps there.
            polish_refine_iter=3)

    def condense(self, Ad, Bd, x0, xr) -> tuple:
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

    def angles_ok(self, G, U) -> bool:
        """|phi_k|, |theta_k| <= angle_max for k = 1..N along the plan U (after
        :meth:`condense` of the same step)."""
        ang = self._C[:, 0:3:2, NU] + (G @ U).reshape(self.N, NX)[:, 0:3:2]
        return bool(np.abs(ang).max() <= self.cfg.angle_max)

    def solve(self, Ad, Bd, x0, xr):
        """Paths 1 and 2: (plan, iterations, path name), the plan (Nu, 3); None when the
        answer needs the sparse QP (path 3)."""
        G, _, H, g = self.condense(Ad, Bd, x0, xr)
        U = self._closed_form(H, g)
        if U is not None:
            if not self.angles_ok(G, U):
                return None      # the box QP's answer would be this U: path 3
            return U.reshape(self.Nu, NU), 0, "closed_form"
        self.box.update(Px=H.ravel()[self._triu], q=g)
        res = self.box.solve(raise_error=False)
        if solved(res):
            U = np.clip(res.x, -self.umax, self.umax)   # OSQP meets them to ~eps
            if self.angles_ok(G, U):
                return U.reshape(self.Nu, NU), res.info.iter, "osqp_condensed"
        return None

    def _closed_form(self, H, g):
        """Path 1: the unconstrained minimiser -H^-1 g when it meets the input box, else
        None."""
        _, U, info = dposv(H, g)                  # Cholesky solve of H U = g
        if info != 0:
            return None
        U = -U
        # NaN fails every comparison, so a non-finite U never passes.
        if (np.abs(U) - self.umax).max() <= 0.0:
            return U
        return None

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

The sparse QP is :mod:`quad_mpc.qp`, the condensed problem :mod:`quad_mpc.condensed`.
The problem against eqs. (35)-(40) as printed: docs/model.md §8.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quad_mpc import lpv
from quad_mpc.condensed import CondensedQp
from quad_mpc.config import MpcConfig
from quad_mpc.qp import SparseQp
from quad_core.rotation import wrap_angle

NX, NU = lpv.NX, lpv.NU


@dataclass
class MpcResult:
    torque: tuple            # (U2, U3, U4) N m, to apply now
    status: str              # "solved", "fallback_shifted", "fallback_pd"
    iterations: int = 0      # OSQP iterations (0 when solved in closed form)
    plan: np.ndarray = field(default=None, repr=False)  # (Nu, 3) planned inputs
    solver: str = "osqp"     # path: "closed_form", "osqp_condensed" or "osqp" (sparse QP)


def state_weights(c: MpcConfig) -> tuple:
    """(stage, terminal) weights on x = (phi, phi_dot, theta, theta_dot, psi, psi_dot): the
    diagonals of Q and P of eq. (37), with the rate weights ``q_rate`` in both."""
    w_stage = np.array([c.q[0], c.q_rate[0], c.q[1], c.q_rate[1], c.q[2], c.q_rate[2]])
    w_term = np.array([c.p[0], c.q_rate[0], c.p[1], c.q_rate[1], c.p[2], c.q_rate[2]])
    return w_stage, w_term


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

    def _build(self) -> None:
        c = self.cfg
        self.N, self.Nu = c.horizon, c.control_horizon
        w_stage, w_term = state_weights(c)
        self.sparse_qp = SparseQp(c, w_stage, w_term)
        self.condensed_qp = CondensedQp(c, w_stage, w_term, *self.model((0.0, 0.0, 0.0, 0.0)))
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the last plan (a new episode starts from scratch)."""
        self.sparse_qp.reset()
        self.condensed_qp.reset()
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
            answer = self.condensed_qp.solve(Ad, Bd, x0, xr)
            if answer is not None:
                plan, iterations, path = answer
                return self._planned(plan, iterations, path)
        plan, iterations = self.sparse_qp.solve(Ad, Bd, x0, xr)
        if plan is None:
            return self._fallback(x0, xr, iterations)
        return self._planned(plan, iterations, "osqp")

    def _planned(self, plan, iterations: int, path: str) -> MpcResult:
        """A solved step: its plan is kept for the fallback, its first move applied."""
        self._plan, self._plan_age = plan, 0
        return MpcResult(tuple(plan[0].tolist()), "solved", iterations, plan, path)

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

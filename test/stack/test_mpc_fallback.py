"""An MPC solve that fails never fails the vehicle: the controller answers with a fallback
(the rest of its last plan, then a saturated PD), counts it, and the loop keeps flying."""
import math

import numpy as np

from quad_backstepping.backstepping import BacksteppingController
from quad_sim.inprocess import fly
from quad_mpc.mpc import LpvMpc
from quad_sim.plant import Plant
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import Hover
from stack_config import tuned_gains, tuned_mpc


def starved():
    """The tuned MPC with an iteration budget OSQP cannot meet at this tolerance. Every
    step goes to OSQP (no closed-form answer for unconstrained steps), so every step fails."""
    c = tuned_mpc()
    c.max_iter, c.eps = 10, 1e-10
    c.condensed = False
    return c


def test_a_failed_solve_answers_with_a_bounded_fallback_and_is_counted():
    cfg = starved()
    mpc = LpvMpc(cfg)
    res = mpc.update((0.3, -0.2, 0.1), (1.0, 0.0, -2.0), (-0.4, 0.4, 1.5), 350.0)
    assert res.status.startswith("fallback")
    assert mpc.failures == 1
    assert all(math.isfinite(u) for u in res.torque)
    assert np.all(np.abs(res.torque) <= np.asarray(cfg.u_max))


def test_the_loop_keeps_flying_when_every_solve_fails():
    plant = Plant(PAPER)
    log = fly(plant, Hover(position=(0.0, 0.0, 2.0)),
              BacksteppingController(PAPER.mass, PAPER.gravity, tuned_gains()),
              LpvMpc(starved()), 10.0, 0.01, initial_position=(1.0, -1.0, 1.0))
    a = log.arrays()
    assert log.outcome == "finished"
    assert log.mpc_failures > 0.5 * len(a["t"])            # most solves did fail
    err = np.abs(a["pos"] - a["ref"])[a["t"] >= 8.0]
    assert err.max() < 0.05                                 # and the vehicle got there

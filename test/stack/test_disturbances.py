"""The tuned stack under disturbances and model error (in-process, the nodes' objects).

The documented nominal disturbance set (README, "Disturbances"): constant wind load
(1.0, 0.5, 0) N with 0.5 N Gauss-Markov gusts (2 s), sensor noise (1 mm, 5 mm/s, 1 mrad,
5 mrad/s), true mass and inertia +20 % against the controllers' model. Requirement: max
error after 5 s <= 0.05 m on every axis, and no failure.
"""
import numpy as np
import pytest

from quad_backstepping.backstepping import BacksteppingController
from quad_sim.inprocess import fly
from quad_mpc.mpc import LpvMpc
from quad_sim.plant import Disturbances, Plant
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import Helix
from stack_config import tuned_gains, tuned_mpc

GAINS = tuned_gains()
WIND = dict(wind_force=(1.0, 0.5, 0.0), gust_std=0.5, gust_time_constant=2.0)
NOISE = dict(position_noise=0.001, velocity_noise=0.005, attitude_noise=0.001,
             rate_noise=0.005)
HEAVY = PAPER.with_(mass=1.8 * 1.2, ixx=0.022 * 1.2, iyy=0.022 * 1.2, izz=0.0439 * 1.2)
LIGHT = PAPER.with_(mass=1.8 * 0.8, ixx=0.022 * 0.8, iyy=0.022 * 0.8, izz=0.0439 * 0.8)


def flight(vehicle, dist, duration=25.0):
    log = fly(Plant(vehicle, dist), Helix(), BacksteppingController(1.8, 9.81, GAINS),
              LpvMpc(tuned_mpc()), duration, 0.01)
    return log.outcome, log.max_error_after(5.0)


@pytest.mark.parametrize("name, vehicle, dist", [
    ("wind and gusts", PAPER, Disturbances(**WIND, seed=3)),
    ("sensor noise", PAPER, Disturbances(**NOISE, seed=4)),
    ("mass and inertia +20 %", HEAVY, Disturbances()),
    ("mass and inertia -20 %", LIGHT, Disturbances()),
    ("nominal set, all at once", HEAVY, Disturbances(**WIND, **NOISE, seed=5)),
])
def test_tuned_stack_keeps_5_cm_under_disturbances(name, vehicle, dist):
    outcome, err = flight(vehicle, dist)
    assert outcome == "finished", name
    assert np.all(err <= 0.05), (name, err)


def test_wind_without_integral_action_leaves_the_predicted_offset():
    # Backstepping has no integrator: a constant force F leaves e = F / (m (1 + ka kb)).
    outcome, err = flight(PAPER, Disturbances(wind_force=(0.0, 0.0, 1.0)))
    k1, k2 = GAINS[0], GAINS[1]
    assert err[2] == pytest.approx(1.0 / (1.8 * (1 + k1 * k2)), rel=0.05)

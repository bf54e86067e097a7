"""The offset-free option (disturbance observer, docs/offset_free.md) on the tuned stack,
in-process (the nodes' objects), against the same flights without it.

The bound: the disturbance set of test_disturbances.py (wind 1 N + 0.5 N gusts, sensor
noise, mass and inertia +-20 %) within 1 cm after 5 s; without the option it is
4.0 / 1.7 / 4.0 cm on the 25 s flight of that file. The paper's law stays the default.
"""
import numpy as np
import pytest

from quad_backstepping.backstepping import BacksteppingController
from quad_mpc.mpc import LpvMpc
from quad_sim.inprocess import fly
from quad_sim.plant import Disturbances, Plant
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import Helix
from stack_config import tuned_gains, tuned_mpc
from test_disturbances import HEAVY, LIGHT, NOISE, WIND   # the documented set

GAINS = tuned_gains()
GOAL = 0.01          # m, every axis, after 5 s
DURATION = 60.0      # s of the helix: three laps, more gust history than the 25 s flights


def flight(vehicle, dist, observer, duration=DURATION):
    ctrl = BacksteppingController(1.8, 9.81, GAINS, disturbance_observer=observer)
    log = fly(Plant(vehicle, dist), Helix(), ctrl, LpvMpc(tuned_mpc()), duration, 0.01)
    return log.outcome, log.max_error_after(5.0)


@pytest.mark.parametrize("vehicle", [HEAVY, LIGHT], ids=["mass+20%", "mass-20%"])
@pytest.mark.parametrize("seed", [5, 6, 7])
def test_the_disturbance_set_within_1_cm_with_the_option(vehicle, seed):
    dist = dict(**WIND, **NOISE, seed=seed)
    out_off, off = flight(vehicle, Disturbances(**dist), observer=False)
    out_on, on = flight(vehicle, Disturbances(**dist), observer=True)
    assert out_off == out_on == "finished"
    assert np.all(on <= GOAL), on                      # measured: <= 0.71 / 0.67 / 0.24 cm
    assert off.max() > 3 * GOAL, off                   # the law alone: about 4 cm
    assert np.all(on < off / 2.5), (on, off)           # every axis, by the option


@pytest.mark.parametrize("name, vehicle, dist", [
    ("wind and gusts", PAPER, dict(**WIND, seed=3)),
    ("sensor noise", PAPER, dict(**NOISE, seed=4)),
    ("mass and inertia +20 %", HEAVY, {}),
    ("mass and inertia -20 %", LIGHT, {}),
])
def test_each_disturbance_alone_within_the_goal(name, vehicle, dist):
    outcome, err = flight(vehicle, Disturbances(**dist), observer=True, duration=25.0)
    assert outcome == "finished", name
    assert np.all(err <= GOAL), (name, err)


def test_the_nominal_helix_is_unchanged_by_the_option():
    # No disturbance: the residual the observer sees is the plant's truth minus its model
    # (RK4, attitude between samples), micrometres; the paper's 0.13 mm stays 0.13 mm.
    out_off, off = flight(PAPER, Disturbances(), observer=False)
    out_on, on = flight(PAPER, Disturbances(), observer=True)
    assert out_off == out_on == "finished"
    assert np.all(on <= 0.2e-3), on                    # measured 0.129 / 0.113 / 0.0003 mm
    np.testing.assert_allclose(on, off, atol=2e-8)


def test_a_constant_force_leaves_no_offset_with_the_option():
    # Without it: F / (m (1 + k1 k2)) = 9.6 mm (test_disturbances.py); with it: none.
    dist = dict(wind_force=(0.0, 0.0, 1.0))
    _, off = flight(PAPER, Disturbances(**dist), observer=False, duration=25.0)
    _, on = flight(PAPER, Disturbances(**dist), observer=True, duration=25.0)
    assert off[2] == pytest.approx(1.0 / (1.8 * (1 + GAINS[0] * GAINS[1])), rel=0.05)
    assert on[2] < 1e-5                                # measured 3 micrometres at 5 s


@pytest.mark.parametrize("start", [(12.0, -3.0, -1.0), (-6.0, 8.0, -1.0)])
def test_a_saturated_start_far_away_still_converges(start):
    # Seconds at the tilt limit: the estimate bleeds towards zero there (no windup).
    ctrl = BacksteppingController(1.8, 9.81, GAINS, disturbance_observer=True)
    log = fly(Plant(PAPER), Helix(), ctrl, LpvMpc(tuned_mpc()), 15.0, 0.01,
              initial_position=start)
    assert log.outcome == "finished"
    a = log.arrays()
    sp_tilt = np.degrees(np.arccos(np.cos(a["att_sp"][:, 0]) * np.cos(a["att_sp"][:, 1])))
    assert sp_tilt.max() <= 35.0 + 1e-6 and sp_tilt.max() >= 34.0
    assert log.max_error_after(12.0).max() < 1e-3

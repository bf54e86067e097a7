"""quad_sim.inprocess.fly: the whole loop of Figure 2 without ROS."""
import math

import numpy as np
import pytest

from quad_backstepping.backstepping import BacksteppingController
from quad_sim.inprocess import fly
from quad_mpc.config import MpcConfig
from quad_mpc.mpc import LpvMpc
from quad_sim.plant import Outcome, Plant
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import make_trajectory

MPC = dict(ts=0.01, horizon=10, control_horizon=5, q=(1e5,) * 3, p=(1e5,) * 3, r=(1, 1, 1),
           q_rate=(300,) * 3)
DURATION, PERIOD = 20.0, 0.01


def _parts():
    return (Plant(PAPER), make_trajectory("paper_helix"),
            BacksteppingController(PAPER.mass, PAPER.gravity, (5.0,) * 6),
            LpvMpc(MpcConfig(**MPC)))


def _fly(parts=None):
    plant, traj, pos, att = parts or _parts()
    return fly(plant, traj, pos, att, DURATION, PERIOD, initial_position=(0.0, 0.0, -1.0))


@pytest.fixture(scope="module")
def log():
    return _fly()


def test_flight_finishes(log):
    assert log.outcome == Outcome.FINISHED
    a = log.arrays()
    n = int(round(DURATION / PERIOD)) + 1
    assert all(v.shape[0] == n for v in a.values())
    assert a["t"][-1] == pytest.approx(DURATION)
    np.testing.assert_allclose(a["pos"][0], (0.0, 0.0, -1.0))
    assert log.mpc_failures == 0


def test_tracking_error_after_transient(log):
    err = log.max_error_after(5.0)
    assert err.shape == (3,)
    # Measured 0.177 mm in x and y, 5e-8 m in z: within 3e-4 m and 1e-6 m.
    assert np.all(err[:2] < 3e-4) and err[2] < 1e-6, err
    # The transient was real: the start is 3.6 m from the reference.
    a = log.arrays()
    assert np.linalg.norm(a["pos"][0] - a["ref"][0]) > 3.5
    assert np.max(np.abs(a["pos"] - a["ref"])[a["t"] < 5.0]) > 1.0


def test_tilt_within_limit(log):
    e = log.arrays()["euler"]
    tilt = np.arccos(np.clip(np.cos(e[:, 0]) * np.cos(e[:, 1]), -1.0, 1.0))
    assert np.max(tilt) <= math.radians(35.0 + 1.0)
    sp = log.arrays()["att_sp"]
    sp_tilt = np.arccos(np.clip(np.cos(sp[:, 0]) * np.cos(sp[:, 1]), -1.0, 1.0))
    assert np.max(sp_tilt) <= math.radians(35.0) + 1e-9


def test_torques_within_mpc_bounds(log):
    u = log.arrays()["u"]
    assert np.all(np.abs(u[:, 1:]) <= np.array(MpcConfig(**MPC).u_max))
    assert np.all(u[:, 0] > 0.0)


def test_two_runs_are_bit_identical(log):
    again = _fly()
    a, b = log.arrays(), again.arrays()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert again.outcome == log.outcome


def test_reusing_the_same_objects_is_bit_identical():
    parts = _parts()
    first = _fly(parts).arrays()
    second = _fly(parts).arrays()          # fly() resets the plant and the MPC
    for k in first:
        assert np.array_equal(first[k], second[k]), k


def test_the_flight_does_not_depend_on_the_plant_substep(log):
    # The RK4 sub-step (quad_sim.plant.MAX_SUBSTEP) is far below anything the closed loop
    # sees: a 10x finer one flies the same helix to the loop's round-off floor (~1e-7 m;
    # the saturated start amplifies last-bit differences).
    plant, traj, pos, att = _parts()
    fine = _fly((Plant(PAPER, max_substep=plant.max_substep / 10), traj, pos, att))
    assert fine.outcome == Outcome.FINISHED
    assert np.abs(fine.arrays()["pos"] - log.arrays()["pos"]).max() < 1e-6

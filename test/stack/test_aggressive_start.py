"""Aggressive starts: 10 m and more from the reference, the tuned stack
saturates (tilt limit, thrust limit, rotor speeds) but never tumbles, and converges.

Measured with these cases (tuned gains, 100 Hz, in-process): tilt peaks at the 35 deg limit
(+0.33 deg of attitude-loop overshoot), the error after 15 s is < 1e-10 m at hover and
0.13 mm on the helix. A 10 m descent undershoots the target by 3.1 m: the position law is
limited in acceleration and tilt, not in speed, so it brakes late (no tumble, though).
"""
import math

import numpy as np
import pytest

from quad_backstepping.backstepping import BacksteppingController
from quad_sim.inprocess import fly
from quad_mpc.mpc import LpvMpc
from quad_sim.plant import Plant
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import Helix, Hover
from stack_config import tuned_gains, tuned_mpc

GAINS = tuned_gains()
MAX_TILT_DEG = 35.0


class SpeedWatchingPlant(Plant):
    """The plant, remembering the fastest and slowest rotor speed it was ever asked for."""

    def reset(self, *a, **k):
        super().reset(*a, **k)
        self.omega_seen = [math.inf, -math.inf]

    def step(self, u, dt):
        out = super().step(u, dt)
        self.omega_seen = [min(self.omega_seen[0], *self.omega),
                           max(self.omega_seen[1], *self.omega)]
        return out


@pytest.mark.parametrize("start, trajectory", [
    ((10.0, 0.0, 2.0), Hover()),              # 10 m sideways
    ((-6.0, 8.0, -1.0), Hover()),             # 10 m sideways and 3 m below
    ((0.0, 0.0, 12.0), Hover()),              # 10 m above
    ((12.0, -3.0, -1.0), Helix()),            # the study's helix from 10+ m away
], ids=["10m-x", "10m-xy-below", "10m-above", "helix-12m-off"])
def test_a_start_10_m_away_saturates_but_does_not_tumble(start, trajectory):
    plant = SpeedWatchingPlant(PAPER)
    log = fly(plant, trajectory, BacksteppingController(PAPER.mass, PAPER.gravity, GAINS),
              LpvMpc(tuned_mpc()), 15.0, 0.01, initial_position=start)
    a = log.arrays()
    assert log.outcome == "finished"
    assert log.mpc_failures == 0
    roll, pitch = a["euler"][:, 0], a["euler"][:, 1]
    tilt = np.degrees(np.arccos(np.cos(roll) * np.cos(pitch)))
    assert tilt.max() <= MAX_TILT_DEG + 1.0                 # tilt limit holds (never tumbles)
    assert tilt.max() >= MAX_TILT_DEG - 1.0 or start[:2] == (0.0, 0.0)   # and was reached
    sp_tilt = np.degrees(np.arccos(np.cos(a["att_sp"][:, 0]) * np.cos(a["att_sp"][:, 1])))
    assert sp_tilt.max() <= MAX_TILT_DEG + 1e-6             # the setpoint never asks more
    lo, hi = plant.omega_seen
    assert PAPER.omega_min - 1e-9 <= lo and hi <= PAPER.omega_max + 1e-9
    u1 = a["u"][:, 0]
    assert np.all(u1 >= 0.0) and np.all(np.isfinite(a["u"]))
    err = np.abs(a["pos"] - a["ref"])[a["t"] >= 12.0]
    assert err.max() < 1e-3                                 # and it gets there

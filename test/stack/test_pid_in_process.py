"""The PID loops (quad_pid) fly the study's vehicle in one process (the plant's own dynamics,
rotors and mixer): hover from an offset and the paper helix, PID over PID and in mixed
pairs with the study's LPV-MPC attitude loop and the SE(3) loops (quad_se3)."""
from __future__ import annotations

import numpy as np
import pytest

from quad_se3.geometric import SE3PositionGains
from quad_sim.plant import Disturbances
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import Helix, make_trajectory
from stack_config import pair_flight

PAIRS = [("pid", "pid"), ("pid", "mpc"), ("pid", "se3"), ("se3", "pid")]


def fly(trajectory, position, attitude, duration=25.0, start=(0.0, 0.0, -1.0),
        disturbances=None):
    """(max |p - p_d| per axis after 5 s, max tilt in deg) of one flight."""
    return pair_flight(trajectory, position, attitude, duration, start, disturbances)


def tilt_bound(attitude):
    # The setpoint's tilt is limited to 35 deg. The PID attitude loop (rate-limited) and the
    # MPC (angle_max) hold the vehicle within a degree of it; the SE(3) attitude law has no
    # such limit, and with its setpoint feed-forward bounded (5 rad/s, 50 rad/s^2: the jump
    # of the saturated start is not fed forward whole) it overshoots by up to ~8 deg there.
    return 45.0 if attitude == "se3" else 36.0


@pytest.mark.parametrize("position, attitude", PAIRS)
def test_hover_from_an_offset(position, attitude):
    hover = make_trajectory("hover", position=(1.0, -1.0, 2.0), step_position=(1.0, -1.0, 2.0))
    err, tilt = fly(hover, position, attitude, duration=15.0, start=(0.0, 0.0, 1.0))
    print(f"{position} position + {attitude} attitude, hover: max error after 5 s "
          f"{err * 1e3} mm, max tilt {tilt:.1f} deg")
    # Measured: at most 0.17 mm on any axis and pair.
    assert np.all(err < 2e-3), err
    assert tilt < tilt_bound(attitude), tilt


@pytest.mark.parametrize("position, attitude", PAIRS)
def test_the_paper_helix(position, attitude):
    err, tilt = fly(Helix(), position, attitude)
    print(f"{position} position + {attitude} attitude, helix: max error after 5 s "
          f"{err * 1e3} mm, max tilt {tilt:.1f} deg")
    # Measured (x / y / z, mm): PID + PID 0.002 / 0.05 / 0.29, PID + MPC 0.14 / 0.11 / 0.28,
    # PID + SE(3) 0.88 / 0.54 / 0.29, SE(3) + PID 0.45 / 0.07 / 0.02.
    assert np.all(err < 2e-3), err
    assert tilt < tilt_bound(attitude), tilt


def test_the_integrators_hold_a_constant_wind():
    # A constant 1 N wind load on every axis: the PID's velocity integrators take it up and
    # no offset remains; so does the SE(3) position loop's disturbance observer, on by
    # default (Lee et al.'s law without it settles at F / (m kx) = 93 / 93 / 69 mm here:
    # src/quad_se3/test/test_se3_offset_free.py).
    wind = Disturbances(wind_force=(1.0, -1.0, 1.0))
    err, _ = fly(Helix(), "pid", "pid", disturbances=wind)
    err_se3, _ = fly(Helix(), "se3", "se3", disturbances=wind)
    # Measured: PID 0.16 / 0.09 / 0.27 mm, SE(3) 0.27 / 0.10 / 0.01 mm.
    assert np.all(err < 2e-3), err
    assert np.all(err_se3 < 2e-3), err_se3
    plain = 1.0 / (PAPER.mass * np.array(SE3PositionGains().kx))
    assert np.all(plain > 0.05), plain       # the offset the observer takes away

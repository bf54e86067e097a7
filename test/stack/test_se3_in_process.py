"""The SE(3) loops (quad_se3) fly the study's vehicle in one process (the plant's own
dynamics, rotors and mixer): hover from an offset and the paper helix, alone and with the
SE(3) position loop over the study's LPV-MPC attitude loop (a mixed pair)."""
from __future__ import annotations

import numpy as np
import pytest

from quad_trajectory.trajectories import Helix, make_trajectory
from stack_config import pair_flight


def fly(trajectory, attitude="se3", duration=25.0, start=(0.0, 0.0, -1.0)):
    return pair_flight(trajectory, "se3", attitude, duration, start)


@pytest.mark.parametrize("attitude", ["se3", "mpc"])
def test_hover_from_an_offset(attitude):
    hover = make_trajectory("hover", position=(1.0, -1.0, 2.0), step_position=(1.0, -1.0, 2.0))
    err, tilt = fly(hover, attitude, duration=15.0, start=(0.0, 0.0, 1.0))
    assert np.all(err < 0.01), err
    assert tilt < 35.0 + 1.0


@pytest.mark.parametrize("attitude", ["se3", "mpc"])
def test_the_paper_helix(attitude):
    err, tilt = fly(Helix(), attitude)
    print(f"SE(3) position + {attitude} attitude, helix: max error after 5 s {err} m, "
          f"max tilt {tilt:.1f} deg")
    # Measured: 0.32 / 0.08 / 0.01 mm (SE(3) + SE(3)), 0.71 / 0.70 / 0.01 mm (SE(3) + MPC).
    assert np.all(err < 2e-3), err
    # The setpoint's tilt is limited to 35 deg; the MPC holds the attitude within it
    # (angle_max), the SE(3) attitude law has no such constraint and overshoots it by ~4 deg
    # in the saturated climb of the start.
    assert tilt < (36.0 if attitude == "mpc" else 40.0), tilt

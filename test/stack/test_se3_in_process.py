"""The SE(3) loops (quad_se3) fly the study's vehicle in one process (the plant's own
dynamics, rotors and mixer): hover from an offset and the paper helix, alone and with the
SE(3) position loop over the study's LPV-MPC attitude loop (a mixed pair)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_core.contract import omega_d
from quad_core.rotation import body_rates_to_euler_rates, quat_to_matrix
from quad_mpc.mpc import LpvMpc
from quad_se3.geometric import SE3AttitudeController, SE3PositionController, matrix_zyx
from quad_sim.plant import Outcome, Plant
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import Helix, make_trajectory
from stack_config import tuned_mpc

PERIOD = 0.01


def fly(trajectory, attitude="se3", duration=25.0, start=(0.0, 0.0, -1.0)):
    plant = Plant(PAPER)
    plant.reset(position=start)
    pos = SE3PositionController(PAPER.mass, PAPER.gravity)
    att = SE3AttitudeController() if attitude == "se3" else LpvMpc(tuned_mpc())
    err, tilt = [], []
    for k in range(int(round(duration / PERIOD)) + 1):
        t = k * PERIOD
        meas = plant.measure()
        ref = trajectory.sample(t)
        cmd = pos.update(meas, ref)
        if attitude == "se3":
            R = np.array(quat_to_matrix(*meas.quat))
            torque = att.update(t, R, meas.omega, matrix_zyx(cmd.roll, cmd.pitch, cmd.yaw))
        else:
            e = meas.euler()
            torque = att.update(e, body_rates_to_euler_rates(e[0], e[1], *meas.omega),
                                (cmd.roll, cmd.pitch, cmd.yaw), omega_d(plant.omega)).torque
        if t >= 5.0:
            err.append(np.abs(np.subtract(plant.s[0:3], ref.position)))
        phi, theta, _ = plant.state().euler()
        tilt.append(math.degrees(math.acos(math.cos(phi) * math.cos(theta))))
        out = plant.step((cmd.thrust, *torque), PERIOD)
        assert out == Outcome.RUNNING, (t, out)
    return np.max(err, axis=0), max(tilt)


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

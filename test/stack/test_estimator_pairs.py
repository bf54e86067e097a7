"""Every pair of loops (--position x --attitude) flies the paper helix on the estimate in
one process: the realistic sensors (ICM-42688-P IMU, PrimeX 13 motion capture, 20 ms
latency) and quad_estimator's filter between the plant and the controllers."""
from __future__ import annotations

import numpy as np
import pytest

from quad_core.contract import ATTITUDE_LOOP, POSITION_LOOP, loop_names
from quad_estimator.observer import Observer
from quad_trajectory.trajectories import Helix
from stack_config import pair_flight


@pytest.mark.parametrize("attitude", loop_names(ATTITUDE_LOOP))
@pytest.mark.parametrize("position", loop_names(POSITION_LOOP))
def test_every_pair_flies_the_helix_on_the_estimate_within_a_centimetre(position, attitude):
    obs = Observer(0.01, seed=7)
    err, tilt = pair_flight(Helix(), position, attitude, duration=15.0, observer=obs)
    est = np.array([r[1] for r in obs.log])
    t = np.array([r[0] for r in obs.log])
    late = t >= 5.0
    print(f"{position} + {attitude} on the estimate: max tracking error after 5 s "
          f"{np.round(err * 1e3, 3)} mm, max estimation error "
          f"{np.abs(est[late, :3]).max() * 1e3:.3f} mm, max tilt {tilt:.1f} deg")
    assert np.all(err <= 0.01), err        # the 1 cm, nominal

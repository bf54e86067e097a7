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


@pytest.mark.parametrize("position, attitude", [("backstepping", "mpc"), ("se3", "se3"),
                                                ("pid", "pid")])
def test_under_wind_and_mass_error_the_estimate_flies_as_the_truth(position, attitude):
    """Wind 1.1 N with 0.5 N gusts, mass and inertia +20 %: the tracking error is the
    controllers' (no integral action in the study's backstepping; SE(3)'s disturbance
    observer removes most of it); the estimator adds what
    its own error (~0.3 mm) can, well within ten pose-noise sigmas."""
    from quad_sim.plant import Disturbances
    from quad_sim.sensors import PRIMEX13
    dist = lambda: Disturbances(wind_force=(1.0, 0.5, 0.0), gust_std=0.5, seed=3)  # noqa: E731
    truth, _ = pair_flight(Helix(), position, attitude, 25.0, disturbances=dist(), scale=1.2)
    est, _ = pair_flight(Helix(), position, attitude, 25.0, disturbances=dist(), scale=1.2,
                         observer=Observer(0.01, seed=3))
    print(f"{position} + {attitude}, wind and +20 % mass: max error after 5 s on the truth "
          f"{np.round(truth * 1e3, 1)} mm, on the estimate {np.round(est * 1e3, 1)} mm")
    assert np.all(np.abs(est - truth) <= 10.0 * PRIMEX13.position_noise), (est, truth)

"""The default (tuned) configuration, read from the packages' own params files, for tests
and benchmarks that compose the stack in one process without ROS."""
from __future__ import annotations

from pathlib import Path

import yaml

SRC = Path(__file__).resolve().parent.parent / "src"


def params(package: str, config: str = "tuned") -> dict:
    doc = yaml.safe_load((SRC / package / "config" / f"{config}.yaml").read_text())
    return doc["/**"]["ros__parameters"]


def tuned_gains() -> tuple:
    p = params("quad_backstepping")
    return tuple(float(p[f"k{i}"]) for i in range(1, 7))


def tuned_mpc():
    from quad_mpc.config import MpcConfig
    p = params("quad_mpc")
    return MpcConfig(ts=p["ts"], horizon=p["horizon"], control_horizon=p["control_horizon"],
                     q=tuple(p["q"]), p=tuple(p["p"]), r=tuple(p["r"]),
                     q_rate=tuple(p["q_rate"]), discretization=p["discretization"])


def pair_flight(trajectory, position: str, attitude: str, duration: float = 25.0,
                start=(0.0, 0.0, -1.0), disturbances=None) -> tuple:
    """(max |p - p_d| per axis after 5 s, max tilt in deg) of a pair of loops with their
    default gains (the tuned LPV-MPC) flown in one process on the study's vehicle at 100 Hz;
    AssertionError if the flight ends early."""
    import numpy as np
    from quad_mpc.mpc import LpvMpc
    from quad_pid.pid import PidAttitudeController, PidPositionController
    from quad_se3.geometric import SE3AttitudeController, SE3PositionController
    from quad_sim.inprocess import fly
    from quad_sim.plant import Plant
    from quad_sim.vehicle import PAPER
    pos = {"pid": PidPositionController, "se3": SE3PositionController}[position](
        PAPER.mass, PAPER.gravity)
    att = {"pid": PidAttitudeController, "se3": SE3AttitudeController,
           "mpc": lambda: LpvMpc(tuned_mpc())}[attitude]()
    log = fly(Plant(PAPER, disturbances), trajectory, pos, att, duration, 0.01,
              initial_position=start)
    assert log.outcome == "finished", log.outcome
    e = np.asarray(log.euler)
    tilt = np.degrees(np.arccos(np.cos(e[:, 0]) * np.cos(e[:, 1])))
    return log.max_error_after(5.0), float(np.max(tilt))

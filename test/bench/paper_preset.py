"""What the study's printed configuration (Table 1, Ts = 0.1 s) does, and the smallest
changes that make it meet the paper's bounds (0.1 m in x and y, 0.15 m in z after 5 s).

In-process (quad_sim.inprocess: the same objects the nodes run, no DDS), full 200 s
paper_helix from (0, 0, -1). Prints a markdown table; run with ``./quad bench --paper``.
"""
from __future__ import annotations


import numpy as np

from quad_backstepping.backstepping import PAPER_GAINS, BacksteppingController
from quad_sim.inprocess import fly
from quad_mpc.config import MpcConfig
from quad_mpc.mpc import LpvMpc
from quad_sim.plant import Plant
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import Helix

CASES = [
    # label, control period, MPC changes, gains
    ("Table 1 as printed (Ts 0.1, Euler)", 0.1, {}, PAPER_GAINS),
    ("Table 1, exact ZOH", 0.1, {"discretization": "zoh"}, PAPER_GAINS),
    ("Table 1, loop at 100 Hz, MPC Ts 0.1", 0.01, {}, PAPER_GAINS),
    ("Table 1, gains all 3.0", 0.1, {}, (3.0,) * 6),
    ("Table 1, gains all 1.5", 0.1, {}, (1.5,) * 6),
    ("Table 1, gains all 1.5, exact ZOH", 0.1, {"discretization": "zoh"}, (1.5,) * 6),
    ("Table 1, Q = P = 500, gains 3.0, ZOH", 0.1,
     {"discretization": "zoh", "q": (500.0,) * 3, "p": (500.0,) * 3}, (3.0,) * 6),
]


def run(period, mpc_changes, gains, duration=200.0):
    cfg = MpcConfig(**mpc_changes)
    log = fly(Plant(PAPER), Helix(), BacksteppingController(PAPER.mass, PAPER.gravity, gains),
              LpvMpc(cfg), duration, period)
    err = log.max_error_after(5.0)
    eul = np.asarray(log.euler)
    tilt = np.degrees(np.max(np.arccos(np.cos(eul[:, 0]) * np.cos(eul[:, 1]))))
    return log.outcome, err, tilt


def main() -> str:
    lines = ["| case | outcome | max err x | y | z (m, t >= 5 s) | max tilt | meets paper |",
             "|---|---|---|---|---|---|---|"]
    for label, period, ch, gains in CASES:
        out, e, tilt = run(period, ch, gains)
        ok = out == "finished" and e[0] <= 0.1 and e[1] <= 0.1 and e[2] <= 0.15
        lines.append(f"| {label} | {out} | {e[0]:.3g} | {e[1]:.3g} | {e[2]:.3g} | "
                     f"{tilt:.1f} deg | {'yes' if ok else 'no'} |")
    table = "\n".join(lines)
    print(table)
    return table


if __name__ == "__main__":
    main()

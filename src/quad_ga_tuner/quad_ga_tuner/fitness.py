"""Fitness of a gain vector: what one episode of the helix costs (ROS-free). Lower is better.

Per axis a in {x, y, z}:

    J_a = ITAE_a = sum_k t_k |r_a(t_k) - p_a(t_k)| dt        (m s^2, t = episode time)
          + penalties

ITAE weighs late errors by the time they happen at, so the unavoidable start-up transient
(the study's start is 3.6 m from the reference) counts little and a lasting error a lot.
Penalties, added to every axis:
  * failed episode (diverged, tumbled, flew away, command timeout, a node died or refused
    the gains, or |error| > error_bound on any axis): fail_penalty x (1 + the fraction of the
    episode not flown);
  * tilt past tilt_limit_deg: 10 per degree over;
  * rotor saturation: saturation_weight x the fraction of steps with a rotor at a limit.
The total is J_x + J_y + J_z.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from quad_bringup.metrics import IDX, tilt


# The flight table's keys (quad_bringup.flight_table) that score() reads: an episode's
# recorder takes only these (the state, the reference; the ground truth in their place
# when the plant's sensors are on). Tested: a table of these alone scores as a whole one.
RECORDED = ("state", "truth", "ref")


@dataclass
class FitnessSpec:
    error_bound: float = 5.0          # m
    tilt_limit_deg: float = 35.0
    fail_penalty: float = 1000.0
    saturation_weight: float = 1.0


def failed(reason: str, spec: FitnessSpec | None = None) -> dict:
    """The fitness of an episode that could not be flown: the worst score, on every axis."""
    pen = (spec or FitnessSpec()).fail_penalty * 2.0
    return {"x": pen, "y": pen, "z": pen, "total": 3 * pen, "status": "failed",
            "reason": reason}


def score(table: np.ndarray, outcome: str, duration: float, saturated_steps: int = 0,
          spec: FitnessSpec | None = None) -> dict:
    """Per-axis and total fitness of one episode; ``status`` says why it was penalised."""
    spec = spec or FitnessSpec()
    out = {"status": outcome}
    n = table.shape[0]
    if n < 2:
        pen = spec.fail_penalty * 2.0
        out.update(x=pen, y=pen, z=pen, total=3 * pen,
                   status=outcome if outcome != "finished" else "no_data")
        return out
    t = table[:, IDX["t"]]
    dt = np.diff(t, prepend=t[0])
    penalty = 0.0
    errs = {}
    for a in "xyz":
        e = np.abs(table[:, IDX[f"{a}_ref"]] - table[:, IDX[a]])
        errs[a] = e
        out[a] = float(np.sum(t * e * dt))
    flown = float(t[-1]) / duration if duration > 0 else 1.0
    worst = max(float(np.max(errs[a])) for a in "xyz")
    if not math.isfinite(worst) or worst > spec.error_bound:
        out["status"] = "error_bound" if outcome == "finished" else outcome
    if out["status"] != "finished":
        penalty += spec.fail_penalty * (1.0 + max(0.0, 1.0 - flown))
    over = math.degrees(float(np.nanmax(tilt(table[:, IDX["roll"]], table[:, IDX["pitch"]]))))
    over -= spec.tilt_limit_deg
    if over > 0.0:
        penalty += 10.0 * over
    penalty += spec.saturation_weight * saturated_steps / max(1, n - 1)
    for a in "xyz":
        out[a] = out[a] + penalty if math.isfinite(out[a]) else spec.fail_penalty * 2.0
    out["total"] = out["x"] + out["y"] + out["z"]
    out["penalty"] = penalty
    return out

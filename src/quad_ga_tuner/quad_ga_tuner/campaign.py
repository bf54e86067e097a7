"""The comparison campaign's matrix, metrics and tables (ROS-free).

A campaign flies every controller pair (position loop + attitude loop) on every
trajectory under every condition for N seeds. The seed draws the disturbances (the
plant's seed: gusts, sensor noise) and the initial state (a position offset and small
angles about the default start), so every condition, the nominal one too, has a spread
over seeds. Everything here is a pure function of the campaign's options and the flown
tables: the same seeds and gains give the same table, bit for bit (the plant is lockstep and
deterministic). Wall times are kept out of the tables (they go to timing.json).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from quad_core.contract import ATTITUDE_LOOP, ESTIMATORS, POSITION_LOOP, loop

TRANSIENT = 5.0          # s: errors are taken from here on (the paper reads Figure 7 so)

# Reference parameters of each trajectory; every parameter any trajectory reads is set,
# so an episode's reference does not depend on the episode flown before it.
_REF_BASE = {"radius": 2.0, "period": 20.0, "climb_rate": 0.05, "center": [0.0, 0.0],
             "z0": 2.0, "yaw": 0.0, "amplitude_x": 2.0, "amplitude_y": 2.0,
             "position": [0.0, 0.0, 2.0], "step_position": [0.0, 0.0, 2.0],
             "step_time": 0.0}
TRAJECTORIES = {
    "helix": {"trajectory": "paper_helix"},
    "figure8": {"trajectory": "figure_eight", "period": 12.0},
    # 2 m sideways and 1 m up at once, 5 s in: saturates the tilt of every controller
    "step": {"trajectory": "hover", "position": [0.0, 0.0, 2.0],
             "step_position": [2.0, 0.0, 3.0], "step_time": 5.0},
    "hover": {"trajectory": "hover", "position": [0.0, 0.0, 2.0],
              "step_position": [0.0, 0.0, 2.0]},
}
# Plant parameters of each condition, on top of the same base (the study's vehicle).
_PLANT_BASE = {"vehicle": "paper", "mass_scale": 1.0, "inertia_scale": 1.0,
               "motor_time_constant": 0.0, "wind_force": [0.0, 0.0, 0.0], "gust_std": 0.0,
               "gust_time_constant": 2.0, "position_noise": 0.0, "velocity_noise": 0.0,
               "attitude_noise": 0.0, "rate_noise": 0.0}
# The white noise the plant adds to the state it publishes (without the sensors).
STATE_NOISE = ("position_noise", "velocity_noise", "attitude_noise", "rate_noise")
CONDITIONS = {
    "nominal": {},
    # docs/disturbances.md: wind and gusts, sensor noise, true mass and inertia +20 %
    "disturbed": {"wind_force": [1.0, 0.5, 0.0], "gust_std": 0.5, "position_noise": 0.001,
                  "velocity_noise": 0.005, "attitude_noise": 0.001, "rate_noise": 0.005,
                  "mass_scale": 1.2, "inertia_scale": 1.2},
    "heavy": {"mass_scale": 1.2, "inertia_scale": 1.2},
    "light": {"mass_scale": 0.8, "inertia_scale": 0.8},
    # 20 ms first-order rotor lag; on the realistic drag factor (with the study's d = 1 a
    # lag between rotors is a yaw torque of thousands of N m: docs/disturbances.md)
    "motor_lag": {"motor_time_constant": 0.02, "vehicle": "realistic"},
}
# docs/estimator.md: the IMU and the motion capture with the state estimator in the loop
# (the plant's sensors on). "sensors": the disturbed condition's wind, gusts and +20 % mass
# and inertia without its white state noise (the controllers fly on the estimate, whose
# errors come from the sensors' own noise: docs/compare.md); "sensors_nominal": the
# nominal condition on the estimator.
CONDITIONS["sensors"] = {k: v for k, v in CONDITIONS["disturbed"].items()
                         if k not in STATE_NOISE}
CONDITIONS["sensors_nominal"] = dict(CONDITIONS["nominal"])
# "sensors_light": the same wind and gusts with the true mass and inertia -20 % (the
# other side of the ±20 %: the light condition's scales).
CONDITIONS["sensors_light"] = {**CONDITIONS["sensors"], **CONDITIONS["light"]}
# The conditions flown with a state estimator between the sensors and the controllers
# (the plant's read-only ``sensors`` on: a graph of its own, episode_task).
ESTIMATED = dict.fromkeys(("sensors", "sensors_nominal", "sensors_light"), ESTIMATORS[0])


def estimator(condition: str) -> str:
    """The estimator a condition's graph has ("" for none: the controllers fly the true
    state, or the plant's noisy one)."""
    return ESTIMATED.get(condition, "")
# When the errors are taken from, per trajectory: after the transient, and for the step
# the transient after the step (its settling is in the RMS over the whole episode).
def error_window(trajectory: str) -> float:
    step = TRAJECTORIES[trajectory].get("step_time", 0.0)
    return TRANSIENT + step


HOVER_THRUST = 1.8 * 9.81     # N: m g of the study's vehicle, as every loop's model has it
# The flight table's keys episode_metrics and the path plots read (an episode's recorder
# takes only these; tested: a table of these alone gives the metrics of a whole one).
RECORDED = ("state", "truth", "ref", "thrust", "torque")
START = (0.0, 0.0, -1.0)      # the default initial position (the plant's preset)
START_OFFSET = 0.3            # m: seeded uniform offset per axis
START_ANGLE = math.radians(5.0)   # rad: seeded uniform roll and pitch


@dataclass(frozen=True)
class Episode:
    position: str
    attitude: str
    trajectory: str
    condition: str
    seed: int

    @property
    def pair(self) -> str:
        return f"{self.position}+{self.attitude}"

    def key(self) -> str:
        return f"{self.pair}/{self.trajectory}/{self.condition}/{self.seed}"


def parse_pairs(text: str) -> list:
    """"backstepping+mpc,se3+se3" -> [("backstepping", "mpc"), ("se3", "se3")];
    ValueError naming what is wrong."""
    out = []
    for item in (x.strip() for x in text.split(",")):
        pos, plus, att = item.partition("+")
        if not plus:
            raise ValueError(f"pair {item!r}: write POSITION+ATTITUDE, e.g. se3+mpc")
        loop(POSITION_LOOP, pos)
        loop(ATTITUDE_LOOP, att)
        out.append((pos, att))
    if len(set(out)) != len(out):
        raise ValueError("a pair is listed twice")
    return out


def parse_names(text: str, known: dict, what: str) -> list:
    out = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in out if x not in known]
    if bad or not out:
        raise ValueError(f"unknown {what} {', '.join(bad) or '(none given)'}: one of "
                         f"{', '.join(known)}")
    return out


def matrix(pairs, trajectories, conditions, seeds: int, first_seed: int = 1) -> list:
    return [Episode(p, a, t, c, s) for p, a in pairs for t in trajectories
            for c in conditions for s in range(first_seed, first_seed + seeds)]


def initial_state(seed: int) -> tuple:
    """(initial position, initial roll/pitch/yaw) drawn from ``seed``."""
    rng = np.random.default_rng([seed, 1])
    off = rng.uniform(-START_OFFSET, START_OFFSET, 3)
    ang = rng.uniform(-START_ANGLE, START_ANGLE, 2)
    return ([float(a + b) for a, b in zip(START, off)], [float(ang[0]), float(ang[1]), 0.0])


def episode_params(ep: Episode, duration: float) -> dict:
    """node -> {parameter: value} that make the graph fly ``ep``."""
    pos, euler = initial_state(ep.seed)
    plant = {**_PLANT_BASE, **CONDITIONS[ep.condition], "seed": int(ep.seed),
             "duration": float(duration), "initial_position": pos, "initial_euler": euler}
    ref = {**_REF_BASE, **TRAJECTORIES[ep.trajectory]}
    return {"plant": plant, "reference": ref}


def episode_metrics(table: np.ndarray, status: dict, transient: float = TRANSIENT) -> dict:
    """What one episode shows: outcome, position error from ``transient`` on (max and RMS
    of |r - p|, and the max per axis), the RMS error over the whole episode, control
    effort, max tilt, saturation."""
    from quad_bringup.metrics import IDX, tilt
    out = {"outcome": status.get("outcome", "unknown"),
           "steps": int(status.get("steps", 0))}
    n = table.shape[0]
    sat = int(status.get("saturated_steps", 0))
    out["saturated_fraction"] = sat / max(1, n - 1)
    if n < 2:
        out.update(max_error=math.nan, rms_error=math.nan, rms_error_all=math.nan,
                   max_tilt_deg=math.nan,
                   effort_thrust=math.nan, effort_torque=math.nan)
        return _measured(out, transient)
    t = table[:, IDX["t"]]
    e = np.stack([table[:, IDX[f"{a}_ref"]] - table[:, IDX[a]] for a in "xyz"], axis=1)
    after = t - t[0] >= transient - 1e-9
    ea = e[after] if after.any() else np.full((1, 3), np.nan)
    norm = np.linalg.norm(ea, axis=1)
    out["max_error"] = float(np.max(norm))
    out["rms_error"] = float(np.sqrt(np.mean(norm ** 2)))
    out["rms_error_all"] = float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))
    for i, a in enumerate("xyz"):
        out[f"max_error_{a}"] = float(np.max(np.abs(ea[:, i])))
    out["max_tilt_deg"] = float(np.degrees(np.max(tilt(table[:, IDX["roll"]],
                                                      table[:, IDX["pitch"]]))))
    # RMS of the thrust beyond hover (N) and of the torque vector (N m), over the episode
    out["effort_thrust"] = float(np.sqrt(np.mean((table[:, IDX["u1"]] - HOVER_THRUST) ** 2)))
    tau = table[:, [IDX["u2"], IDX["u3"], IDX["u4"]]]
    out["effort_torque"] = float(np.sqrt(np.mean(np.sum(tau ** 2, axis=1))))
    return _measured(out, transient)


def _measured(out: dict, transient: float) -> dict:
    """A finished flight whose metrics are not all finite numbers (too short for the error
    window, or NaN in the table) is not reported ``finished``: NO_METRICS, with the
    reason."""
    if out["outcome"] != "finished":
        return out
    bad = [m for m in METRICS if not math.isfinite(out.get(m, math.nan))]
    if bad:
        out["outcome"] = NO_METRICS
        out["reason"] = (f"finished after {out['steps']} steps, but {', '.join(bad)} "
                         f"{'is' if len(bad) == 1 else 'are'} not finite (errors are taken "
                         f"from t = {transient:g} s on)")
    return out


METRICS = ("max_error", "rms_error", "rms_error_all", "max_tilt_deg", "effort_thrust",
           "effort_torque", "saturated_fraction")
NO_METRICS = "no_metrics"     # the flight finished, but a metric is not a finite number


def _spread(values) -> dict:
    v = np.array([x for x in values if isinstance(x, (int, float)) and math.isfinite(x)])
    if v.size == 0:
        return {"median": None, "min": None, "max": None, "q1": None, "q3": None}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"median": float(med), "min": float(v.min()), "max": float(v.max()),
            "q1": float(q1), "q3": float(q3)}


def aggregate(results: dict) -> list:
    """results: episode key -> metrics; one row per (pair, trajectory, condition) with the
    spread of each metric over the seeds (over finished episodes) and the outcome counts."""
    cells: dict = {}
    for key in sorted(results, key=_key_order):
        pair, traj, cond, _ = key.split("/")
        cells.setdefault((pair, traj, cond), []).append(results[key])
    rows = []
    for (pair, traj, cond), rs in cells.items():
        done = [r for r in rs if r["outcome"] == "finished"]
        outcomes: dict = {}
        for r in rs:
            outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        rows.append({"pair": pair, "trajectory": traj, "condition": cond, "seeds": len(rs),
                     "outcomes": dict(sorted(outcomes.items())),
                     **{m: _spread(r.get(m) for r in done) for m in METRICS}})
    return rows


def _key_order(key: str):
    pair, traj, cond, seed = key.split("/")
    return (pair, traj, cond, int(seed))


def _mm(s: dict) -> str:
    if s["median"] is None:
        return "—"
    return f"{1e3 * s['median']:.2f} [{1e3 * s['min']:.2f}, {1e3 * s['max']:.2f}]"


def _num(s: dict, fmt: str = "{:.2f}") -> str:
    return "—" if s["median"] is None else fmt.format(s["median"])


def markdown(rows: list, meta: dict) -> str:
    """The table as markdown: medians over the seeds, [min, max] beside the errors."""
    lines = [f"# Controller comparison: {meta['seeds']} seeds, {meta['duration']:g} s "
             f"episodes",
             "",
             f"Position error |r − p| in mm after the transient ({TRANSIENT:g} s; for the "
             f"step {TRANSIENT:g} s after it), median over the seeds [min, max]; RMS all = "
             "over the whole episode, start and step included; tilt in deg, "
             "thrust effort (RMS of U1 − m g) in N, torque effort (RMS |U2..U4|) in N m, "
             "saturation = fraction of steps with a rotor at its limit (medians). Outcomes "
             "count every seed; the spreads are over the finished ones.",
             ""]
    gains = meta.get("gains", {})
    if gains:
        lines += ["Gains: " + "; ".join(f"{k}: {v}" for k, v in gains.items()), ""]
    if meta.get("set"):
        lines += ["Set in every episode of the pairs with that node: "
                  + ", ".join(f"`{x}`" for x in meta["set"]), ""]
    lines += ["| pair | trajectory | condition | max error | RMS error | RMS all | max tilt "
              "| thrust | torque | saturation | outcomes |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        oc = ", ".join(f"{k} {v}" for k, v in r["outcomes"].items())
        lines.append(f"| {r['pair']} | {r['trajectory']} | {r['condition']} | "
                     f"{_mm(r['max_error'])} | {_mm(r['rms_error'])} | "
                     f"{_num(r['rms_error_all'], '{:.3f}')} m | "
                     f"{_num(r['max_tilt_deg'], '{:.1f}')} | {_num(r['effort_thrust'])} | "
                     f"{_num(r['effort_torque'], '{:.3f}')} | "
                     f"{_num(r['saturated_fraction'], '{:.3f}')} | {oc} |")
    return "\n".join(lines) + "\n"


def _sorted(o):
    if isinstance(o, dict):
        return {k: _sorted(o[k]) for k in sorted(o)}
    if isinstance(o, (list, tuple)):
        return [_sorted(v) for v in o]
    return o


def dumps(data) -> str:
    """Strict JSON (NaN and infinities as null: runfolder.json_text) with sorted keys and
    repr-exact floats: equal data, equal bytes."""
    from quad_bringup.runfolder import json_text
    return json_text(_sorted(data))

"""Flight metrics (ROS-free): tracking errors, attitude errors, tilt.

All errors are reference - actual; position in m, angles in rad. "After the transient"
means episode time t >= transient (5 s, as the paper reads its Figure 7).

The plant judges only what it sees (quad_sim.plant.Outcome: NaN, 1000 m away, upside
down); whether a flight that ran its course still tracked the reference is judged here,
from the flight table, which holds both: ``far_off`` when it ends more than
``FAR_OFF_M`` from the reference.
"""
from __future__ import annotations

import math

import numpy as np

from quad_core.rotation import wrap_angle

COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r",
           "x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "yaw_ref",
           "roll_sp", "pitch_sp", "yaw_sp", "u1", "u2", "u3", "u4",
           "omega1", "omega2", "omega3", "omega4")
IDX = {c: i for i, c in enumerate(COLUMNS)}

FAR_OFF_M = 1.0    # m from the reference at the end: no longer tracking it


def tilt(roll, pitch):
    """Angle (rad) between body z and world z for ZYX Euler angles."""
    return np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0))


def summarize(data: np.ndarray, transient: float = 5.0) -> dict:
    """Metrics of a flight table with COLUMNS (one row per control step)."""
    out: dict = {"samples": int(data.shape[0])}
    if data.shape[0] == 0:
        return out
    col = lambda c: data[:, IDX[c]]  # noqa: E731
    t = col("t")
    after = t >= transient
    for ax in "xyz":
        e = col(f"{ax}_ref") - col(ax)
        ea = e[after] if after.any() else np.array([np.nan])
        out[f"max_abs_err_{ax}"] = float(np.max(np.abs(ea)))
        out[f"rms_err_{ax}"] = float(np.sqrt(np.mean(ea ** 2)))
        out[f"max_abs_err_{ax}_all"] = float(np.max(np.abs(e)))
    for name in ("roll", "pitch", "yaw"):
        e = np.array([wrap_angle(a) for a in col(f"{name}_sp") - col(name)])
        out[f"max_abs_err_{name}"] = float(np.max(np.abs(e)))
        out[f"max_abs_err_{name}_after_transient"] = (
            float(np.max(np.abs(e[after]))) if after.any() else math.nan)
    tl = tilt(col("roll"), col("pitch"))
    out["max_tilt_rad"] = float(np.max(tl))
    out["max_tilt_deg"] = float(np.degrees(np.max(tl)))
    out["sim_time_s"] = float(t[-1] - t[0])
    out.update(off_reference(data))
    return out


def off_reference(data: np.ndarray) -> dict:
    """The distance (m) from the reference at the last step, and whether that is far off."""
    last = data[-1]
    d = math.dist([last[IDX[c]] for c in ("x", "y", "z")],
                  [last[IDX[c]] for c in ("x_ref", "y_ref", "z_ref")])
    return {"final_position_error_m": d, "far_off": bool(not d <= FAR_OFF_M)}

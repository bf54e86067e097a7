"""Flight metrics (ROS-free): tracking errors, attitude errors, tilt; and the flight table's
CSV form (``flight.csv``).

All errors are reference - actual; position in m, angles in rad. "After the transient"
means episode time t >= transient (5 s, as the paper reads its Figure 7).

The plant judges only what it sees (quad_sim.plant.Outcome: NaN, 1000 m away, upside
down); whether a flight that ran its course still tracked the reference is judged here,
from the flight table, which holds both: ``far_off`` when it ends more than
``FAR_OFF_M`` from the reference.
"""
from __future__ import annotations

import io
import math
import os

import numpy as np

from quad_core.rotation import wrap_angle

COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r",
           "x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "yaw_ref",
           "roll_sp", "pitch_sp", "yaw_sp", "u1", "u2", "u3", "u4",
           "omega1", "omega2", "omega3", "omega4")
IDX = {c: i for i, c in enumerate(COLUMNS)}
CSV_HEADER = ",".join(COLUMNS)


def csv_text(table: np.ndarray) -> str:
    """``flight.csv`` of a table: the COLUMNS header, one row per line, ``%.9g``."""
    buf = io.StringIO()
    np.savetxt(buf, np.asarray(table, dtype=float).reshape(-1, len(COLUMNS)), delimiter=",",
               header=CSV_HEADER, comments="", fmt="%.9g")
    return buf.getvalue()


def parse_csv(text: str, name: str = "flight.csv") -> tuple:
    """(table, cut) of a ``flight.csv`` text. ``flight.csv`` is appended as a flight goes, so
    a writer stopped mid-line leaves a last line without its newline: that line is ``cut``
    (its text, "" when there is none) and left out; every complete line is kept. ValueError
    saying where, for anything else: another header, a row that is not len(COLUMNS)
    numbers."""
    lines = text.split("\n")
    cut = lines.pop()                   # "" when the text ends with a newline
    if not lines:                       # not even the header is complete
        if not CSV_HEADER.startswith(cut):
            raise ValueError(f"{name} is not a flight table (its first line is not the "
                             f"header {COLUMNS[0]},{COLUMNS[1]},...)")
        return np.zeros((0, len(COLUMNS))), cut
    if lines[0].rstrip("\r") != CSV_HEADER:
        raise ValueError(f"{name} is not a flight table (its first line is not the header "
                         f"{COLUMNS[0]},{COLUMNS[1]},...)")
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        cells = line.rstrip("\r").split(",")
        try:
            if len(cells) != len(COLUMNS):
                raise ValueError(f"{len(cells)} cells, not {len(COLUMNS)}")
            rows.append([float(c) for c in cells])
        except ValueError as e:
            raise ValueError(f"{name} line {n} is not a row of the flight table "
                             f"({str(e).splitlines()[0][:80]})") from None
    return np.array(rows, dtype=float).reshape(-1, len(COLUMNS)), cut


def regular_file(path, what: str) -> None:
    """ValueError unless ``path`` is a regular file (or a link to one): a folder, a broken
    link, a pipe or a device where a run folder holds ``what`` is said as such, and never
    opened (a pipe would block the reader)."""
    import stat
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise ValueError(f"{path} is a broken link, not {what}") from None
    if stat.S_ISDIR(mode):
        raise ValueError(f"{path} is a folder, not {what}")
    if not stat.S_ISREG(mode):
        raise ValueError(f"{path} is not a regular file, not {what}")


def read_csv_cut(path) -> tuple:
    """(table, cut) of a ``flight.csv`` file (see :func:`parse_csv`); OSError, or ValueError
    when it is not a flight table (a folder, not text, garbage)."""
    path = os.fspath(path)
    regular_file(path, "a flight table")
    with open(path, "rb") as f:
        data = f.read()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a flight table (not text)") from None
    return parse_csv(text, path)


def read_csv(path) -> np.ndarray:
    """The complete rows of a ``flight.csv`` (a cut last line left out)."""
    return read_csv_cut(path)[0]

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
    out.update(off_reference(data, transient))
    return out


def off_reference(data: np.ndarray, transient: float = 5.0) -> dict:
    """The distance (m) from the reference at the last step, and whether that is far off.
    A flight that ends inside its first ``transient`` s is still converging (the error
    metrics start there too): it is not judged, ``far_off`` is False."""
    last = data[-1]
    d = math.dist([last[IDX[c]] for c in ("x", "y", "z")],
                  [last[IDX[c]] for c in ("x_ref", "y_ref", "z_ref")])
    judged = last[IDX["t"]] - data[0, IDX["t"]] >= transient
    return {"final_position_error_m": d, "far_off": bool(judged and not d <= FAR_OFF_M)}

"""What ``fly`` says of a flight once it is over: the record's check (:func:`check_record`),
summary.json, the figures and the console report, for one
:class:`quad_bringup.launcher.Flight`."""
from __future__ import annotations

import math
import sys

import numpy as np

from quad_bringup.metrics import COLUMNS, FAR_OFF_M
from quad_bringup.runfolder import disk_problem
from quad_core.lockstep import ENDED, FINISHED

# What fly decides of a finished flight: the run folder lacks steps, or the flight ended
# far off the reference.
RECORD_INCOMPLETE, FAR_OFF = "record_incomplete", "far_off"
DEADLINE_KEYS = ("command_latency_ms_p50", "command_latency_ms_p99", "command_latency_ms_max",
                 "late_steps", "missed_states", "max_loop_gap_ms", "waiting_steps")


def check_record(table, steps: int, period_ns: int, stamp_counts: dict, lockstep: bool,
                 flown: bool = True, frame_periods: dict | None = None) -> dict:
    """Does the run folder hold every step the plant flew (``flown``: an episode ran)?
    Both modes step the plant at a fixed period, so flight.csv must have a row for each
    step t = 0, dt, ..., steps dt; what it lacks is said (how many steps, the largest hole
    in s). In lockstep no cell may be empty either, and every recorded lockstep topic has
    a message for each step, or for each of its frames (``frame_periods``: topic -> ns
    between them, quad_core.contract.frame_grids); a real-time flight records what crossed
    the graph (a late command is not a lost one: its cells may be empty)."""
    out = {"rows": int(len(table)), "expected_rows": steps + 1, "complete": True,
           "problem": ""}
    if not flown:
        return out
    problems = []
    k = np.rint(table[:, 0] * 1e9 / period_ns) if len(table) else np.zeros(0)
    if lockstep:
        problems += _lockstep_rows(table, steps, k)
        if len(table):
            out["missing_steps"] = int(steps + 1 - len(np.unique(k)))
        periods = frame_periods or {}
        due = {t: steps * period_ns // periods.get(t, period_ns) + 1 for t in stamp_counts}
        short = {t: n for t, n in stamp_counts.items() if n < due[t]}
        if short:
            problems.append("flight.mcap lacks steps of " + ", ".join(
                f"{t} ({n} of {due[t]})" for t, n in sorted(short.items())))
        out["mcap_stamps"] = stamp_counts
    else:
        held = np.unique(k[(k >= 0) & (k <= steps)]).astype(np.int64)
        lost = steps + 1 - len(held)
        # A hole: the steps between two held ones, or before the first / after the last.
        edges = np.concatenate(([-1], held, [steps + 1]))
        hole = int(np.max(np.diff(edges)) - 1)
        out.update(missing_steps=int(lost), largest_hole_s=hole * period_ns * 1e-9)
        if lost:
            problems.append(f"flight.csv lacks {lost} of {steps + 1} steps (the largest "
                            f"hole {hole * period_ns * 1e-9:.2f} s)")
    if problems:
        out.update(complete=False, problem="; ".join(problems))
    return out


def _lockstep_rows(table, steps: int, k) -> list:
    problems = []
    if len(table) != steps + 1:
        problems.append(f"flight.csv has {len(table)} of {steps + 1} steps")
    if len(table):
        gaps = int(np.count_nonzero(np.diff(k) != 1))
        if gaps or k[0] != 0:
            problems.append(f"{gaps} gaps in the steps of flight.csv")
        empty = int(np.count_nonzero(np.isnan(table).any(axis=1)))
        if empty:
            problems.append(f"{empty} rows with empty cells")
    return problems


def _frame_periods(f) -> dict:
    """The recorded topic -> ns between its frames, of the topics published every few
    steps (quad_core.contract.frame_grids of the plant's parameters)."""
    from quad_bringup.bag import resolve
    from quad_core.contract import frame_grids
    return {resolve(t, f.a.namespace): g[0] for t, g in frame_grids(f.plant_values).items()}


def write_summary(f) -> None:
    """summary.json: the metrics, the record's check and fly's verdict on the flight."""
    from quad_bringup.metrics import summarize
    rec = f.recording.table if f.recording is not None else None
    f.table = np.concatenate(f.chunks) if f.chunks else np.zeros((0, len(COLUMNS)))
    f.plant = plant = dict(rec.status) if rec is not None else {}
    f.summary = summarize(f.table)
    steps = _steps_flown(f, int(plant.get("steps", 0)))
    cut = _cut_off(f, steps)
    f.record = record = check_record(f.table[:len(f.table) - cut], steps - cut, f.period_ns,
                                     f.stamp_counts, f.lockstep,
                                     flown=int(plant.get("episode", "0") or 0) > 0,
                                     frame_periods=_frame_periods(f))
    if cut:
        record["cut_off_step"] = (
            f"step {steps} (t = {steps * f.period_ns * 1e-9:.2f} s): the plant stopped "
            "inside it, so its row lacks what the plant had not yet been sent or published; "
            "the record is checked up to the step before")
        steps -= 1
    record["foreign_publishers_seen"] = plant.get("foreign_publishers_seen", "")
    record["refused_by_recorder"] = rec.refused() if rec is not None else {}
    record["table_conflicts"] = rec.conflicts if rec is not None else 0
    flight_status = f.status
    _judge(f)
    f.summary.update(_summary_fields(f, flight_status, steps))
    if rec is not None:
        f.summary.update(rec.estimation.summary())
    if not f.lockstep:
        f.summary["deadlines"] = {k: _num(plant.get(k)) for k in DEADLINE_KEYS}
        f.summary["failsafe_steps"] = int(plant.get("failsafe_steps", 0))
        f.summary["realtime_priority"] = f.priority
    if steps > 0:
        f.summary["cpu_ms_per_step"] = sum(f.summary["cpu_s"].values()) * 1e3 / steps
    if f.run.error(f.recording) is not None:
        record.update(complete=False, problem=f.message, kept=f.run.kept(f.mcap_info))
    f.run.write_summary(f.summary)
    f.status, f.message = f.summary["exit_status"], f.summary["message"]


def _plant_ended(f) -> bool:
    """The flight ended on the plant's own word: its last status names the episode's end.
    Not fly's status: fly's own endings (Ctrl-C's "aborted", a node dead, its timeout) stop
    a plant whose last status is from before the steps recorded since."""
    return f.plant.get("outcome") in ENDED


def _steps_flown(f, steps: int) -> int:
    """The plant's step count from its last status. A flight that did not end on the
    plant's own word (Ctrl-C, the plant silent, a node dead, fly's timeout) has its last
    status from before the steps recorded since: the last row's step then."""
    if not _plant_ended(f) and len(f.table):
        return max(steps, int(round(f.table[-1, 0] * 1e9 / f.period_ns)))
    return steps


def _cut_off(f, steps: int) -> int:
    """1 when a lockstep flight that did not end on the plant's own word has a last row
    with empty cells: the plant was stopped or killed inside that step, after it published
    the step's state and before the step's commands came back (a step it never flew)."""
    if (f.lockstep and not _plant_ended(f) and len(f.table) > 1
            and int(round(f.table[-1, 0] * 1e9 / f.period_ns)) == steps
            and np.isnan(f.table[-1]).any()):
        return 1
    return 0


def _judge(f) -> None:
    """A finished flight is not a success when its record lacks steps or it ended far
    off the reference."""
    if f.status == FINISHED and not f.record["complete"]:
        f.status = RECORD_INCOMPLETE
        f.message = f.record["problem"]
    elif f.status == FINISHED and f.summary.get("far_off"):
        f.status = FAR_OFF
        f.message = (f"finished {f.summary['final_position_error_m']:.2f} m off the "
                     f"reference (more than {FAR_OFF_M} m at the end)")


def _summary_fields(f, flight_status: str, steps: int) -> dict:
    a, plant, period_ns = f.a, f.plant, f.period_ns
    wall = (f.t_end - f.t_first) if f.t_first else math.nan
    sim_time = steps * period_ns * 1e-9          # what the plant flew, from its status
    return {
        "config": a.config, "position_loop": a.position, "attitude_loop": a.attitude,
        "exit_status": f.status, "flight_outcome": flight_status,
        "message": f.message, "wall_time_s": wall, "sim_time_s": sim_time,
        "steps": steps, "real_time_factor": sim_time / wall if wall else math.nan,
        "control_period_s": period_ns * 1e-9,
        "saturated_steps": int(plant.get("saturated_steps", 0)),
        "plant_refused_inputs": int(plant.get("refused_inputs", 0)),
        "plant_refused": plant.get("refused", ""),
        "resent_ticks": int(plant.get("resent_ticks", 0)),
        "held_for_foreign_publishers_s": float(plant.get("foreign_held_s", 0.0)),
        "record": f.record,
        "node_exit_codes": f.codes, "ros_domain_id": f.domain,
        "gains_file": a.gains, "overrides": f.overrides, **f.mcap_info,
        # MiB per process after RSS_WARMUP_S of simulated flight and at the end
        "rss_mb": {k: {"start": (f.rss_start or {}).get(k, math.nan), "end": v}
                   for k, v in f.rss_end.items()},
        # CPU s per process from the first step to the end (2 cores: the graph is
        # CPU-bound when their sum per step nears twice the wall time per step)
        "cpu_s": {k: v - f.cpu_first.get(k, math.nan) for k, v in f.cpu_end.items()}}


def draw_plots(f) -> None:
    """The figures (not with --no-plots, a failed disk or fewer than two rows); a disk
    that refuses them changes the outcome and summary.json says so."""
    run, run_dir, a = f.run, f.run.path, f.a
    if run.error(f.recording) is None and not a.no_plots and len(f.table) > 1:
        from quad_bringup.plots import plot_flight
        try:
            plot_flight(f.table, run_dir, f"({a.config}, {a.position} + {a.attitude})")
            if a.estimator and a.record:
                from quad_bringup.bag import read_estimation
                from quad_bringup.plots import plot_estimation
                plot_estimation(read_estimation(run_dir / "flight.mcap", a.namespace),
                                run_dir, f"({a.estimator})")
        except OSError as e:
            if disk_problem(e) is None:
                raise
            e.filename = e.filename or str(run_dir / "fig*.png")
            _figures_failed(f, e)
    run.release()


def _figures_failed(f, e: OSError) -> None:
    # A figure cut short is no figure: they are all redrawn by ./quad plot RUN. The
    # record itself (flight.csv, flight.mcap) is whole.
    run, run_dir = f.run, f.run.path
    run.fail(e)
    for png in run_dir.glob("fig*.png"):
        try:
            png.unlink()
        except OSError:
            pass
    status, why = run.outcome(f.recording)
    message = f"the figures could not be written: {why} (./quad plot {run_dir} draws them)"
    f.summary.update(exit_status=status, message=message)
    f.record["kept"] = run.kept(f.mcap_info)
    run.write_summary(f.summary)
    f.status, f.message = f.summary["exit_status"], f.summary["message"]


def report(f) -> int:
    """The console report; the exit code (a launcher bug is raised here)."""
    run, say, status, message, record = f.run, f.say, f.status, f.message, f.record
    if f.died is not None:
        say(f"fly: {f.died.name} died; last lines of its log:\n{f.died.log_tail()}")
    bad_exit = {k: v for k, v in f.codes.items() if v not in (0,)}
    say(f"fly: {status} {message}")
    failed = run.error(f.recording) is not None
    if not record["complete"] or failed:
        # One line, whatever --quiet says: what the run folder lacks and what it holds.
        head = f"THE RECORD IS INCOMPLETE: {record['problem']}" if not record["complete"] \
            else f"{status}: {message}"
        kept = f"; kept: {run.kept(f.mcap_info)}" if failed else ""
        kept += f"; {run.summary_problem}" if run.summary_problem else \
            ("; summary.json written" if kept else "")
        print(f"fly: {head}{kept}", file=sys.stderr, flush=True)
    if "max_abs_err_x" in f.summary:
        say("fly: max |error| after 5 s: x {max_abs_err_x:.4f} m, y {max_abs_err_y:.4f} m, "
            "z {max_abs_err_z:.4f} m; max tilt {max_tilt_deg:.1f} deg; "
            "real-time factor {real_time_factor:.1f}".format(**f.summary))
    if bad_exit:
        say(f"fly: nodes that did not exit cleanly: {bad_exit}")
    if f.bug is not None:
        raise f.bug
    print(run.path)
    return 0 if status == FINISHED and not bad_exit else 1


def _num(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return int(x) if x.is_integer() and abs(x) < 2**53 else x


"""``fly``: start the whole node graph, fly one episode, write a run folder.

    fly [--config tuned|paper|FILE-PREFIX] [--duration S] [--gains PARAMS.yaml] ...

Starts plant, reference, a position loop (--position, the study's backstepping by default)
and an attitude loop (--attitude, the study's LPV-MPC by default) as separate processes
(what ``ros2 run`` would start) with ``share/<pkg>/config/<config>.yaml``, in a ROS domain of
its own with localhost-only discovery, records what crosses the graph, stops every process
with SIGINT at the end (or on Ctrl-C) and checks their exit codes. The run folder holds
flight.csv (quad_bringup.metrics.COLUMNS), summary.json, the node logs, the figures and, with
--record (the default), flight.mcap: every topic of the graph (quad_bringup.bag). A disk that
refuses a write (full, read-only, no permission, the folder deleted) ends the flight as
``disk_full`` or ``disk_error``; the graph is stopped as usual and one line says what the
folder kept (RunFolder).
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
from pathlib import Path
import signal
import sys
import threading
import time

import numpy as np

from quad_bringup.metrics import COLUMNS, FAR_OFF_M
from quad_bringup.runfolder import RunFolder, check_name, disk_problem

from quad_bringup.graph import (NODES, Process, cpu_s, gains_files, graph_env, graph_nodes,
                                node_args, pick_domain_id, release_domain_id, rss_mb,
                                scheduling_report, stop_all)
from quad_core.contract import ATTITUDE_LOOP, DEFAULT_LOOPS, POSITION_LOOP, loop_names
from quad_core.dds import DDS_PROFILE_VAR
from quad_core.environment import check_ros_environment
from quad_core.lockstep import ENDED

FINAL = ENDED            # the plant's outcomes that end a flight (quad_core.lockstep)
RECORD_WINDOW = 200      # steps the plant may run ahead of the recorder (lockstep)
REALTIME_NICE = -10      # scheduling priority of the nodes in real-time mode
REALTIME_FIFO = 10       # SCHED_FIFO priority before that (1..99; kernel IRQ threads run at 50)
ACK_PERIOD = 0.02        # s (wall) between the recorder's acknowledgements


def node_specs(config: str, gains: str | None, overrides: dict, namespace: str,
               nodes=NODES) -> list:
    """(package, executable, ros_args) for each node of the graph; ``overrides`` by node
    name."""
    return [(pkg, exe, node_args(pkg, config, overrides.get(node), namespace,
                                 gains_files(gains, node)))
            for pkg, exe, node in nodes]


def parse_overrides(items, nodes=NODES) -> dict:
    """["plant.duration=30", "quad_sim.duration=30", ...] -> {"plant": {"duration": "30"}}:
    keyed by node name (a package name stands for its node in ``nodes``)."""
    from quad_bringup.preflight import PreflightError
    by_package: dict = {}
    for pkg, _, node in nodes:
        by_package.setdefault(pkg, []).append(node)
    names = [n for _, _, n in nodes]
    out: dict = {}
    for it in items or []:
        key, sep, val = it.partition("=")
        who, dot, name = key.partition(".")
        if not sep or not dot or not name:
            raise PreflightError(f"--set wants NODE.PARAM=VALUE, got {it!r}")
        if who in by_package and len(by_package[who]) == 1:
            who = by_package[who][0]
        if who not in names:
            raise PreflightError(f"--set {it!r}: no node {who!r} in this graph "
                                 f"(one of {', '.join(names)}, or its package)")
        out.setdefault(who, {})[name] = val
    return out


class OneLineParser(argparse.ArgumentParser):
    """A usage error is one line (and exit 2): what is wrong, and where to read more."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (v > 0.0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return v


def main(argv=None) -> int:
    ap = OneLineParser(prog="fly", description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="tuned",
                    help="config name in share/<pkg>/config (tuned, paper) [tuned]")
    ap.add_argument("--duration", type=_positive,
                    help="s of simulated flight (default: config)")
    ap.add_argument("--position", default=DEFAULT_LOOPS[POSITION_LOOP],
                    choices=loop_names(POSITION_LOOP),
                    help="position loop [backstepping, the study's]")
    ap.add_argument("--attitude", default=DEFAULT_LOOPS[ATTITUDE_LOOP],
                    choices=loop_names(ATTITUDE_LOOP),
                    help="attitude loop [mpc, the study's LPV-MPC]")
    ap.add_argument("--gains", help="gains params YAML for the loops (e.g. from ./quad tune)")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), help="plant mode")
    ap.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE",
                    help="override one parameter, e.g. backstepping.k1=20.0 (or "
                         "quad_backstepping.k1=20.0: a package stands for its node)")
    ap.add_argument("--namespace", default="", help="namespace of the whole graph")
    ap.add_argument("--runs-dir", default=os.environ.get("QUAD_RUNS_DIR", "runs"))
    ap.add_argument("--name", help="run folder name (default: time stamp + config)")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: a free one)")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--record", action=argparse.BooleanOptionalAction, default=True,
                    help="record every topic of the graph into flight.mcap [on]")
    ap.add_argument("--timeout", type=_positive, default=3600.0,
                    help="s (wall) after which the flight is abandoned")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    try:
        overrides, plant_values, specs = preflight(a)
    except (LookupError, ValueError) as e:
        print(f"fly: {e}", file=sys.stderr)
        return 2
    lockstep = plant_values["mode"] == "lockstep"
    period_ns = int(round(plant_values["control_period"] * 1e9))
    domain = a.domain_id if a.domain_id is not None else pick_domain_id()
    try:
        pair = "" if (a.position, a.attitude) == (DEFAULT_LOOPS[POSITION_LOOP],
                                                   DEFAULT_LOOPS[ATTITUDE_LOOP]) else \
            f"-{a.position}-{a.attitude}"
        run = RunFolder.create(a.runs_dir, a.name, Path(a.config).stem + pair, {
            "config": a.config, "position_loop": a.position, "attitude_loop": a.attitude,
            "ros_domain_id": domain, "overrides": overrides, "gains_file": a.gains,
            "started": dt.datetime.now().isoformat(timespec="seconds")})
    except OSError as e:
        if a.domain_id is None:
            release_domain_id(domain)
        if isinstance(e, FileExistsError):
            print(f"fly: run folder {Path(a.runs_dir) / a.name} exists already; pick "
                  f"another --name", file=sys.stderr)
        else:
            print(f"fly: cannot write the run folder under {a.runs_dir}: "
                  f"{e.strerror or e}", file=sys.stderr)
        return 2
    env = graph_env(domain)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                           "RMW_IMPLEMENTATION", DDS_PROFILE_VAR)
                       if k in env})
    import rclpy
    from quad_core.node_tools import make_executor
    from quad_bringup.recorder import FlightRecorder, GraphRecorder, RecordAck
    from quad_bringup.metrics import summarize

    say = (lambda *x: None) if a.quiet else (lambda *x: print(*x, file=sys.stderr, flush=True))
    from rclpy.signals import SignalHandlerOptions

    def _terminate(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, _terminate)
    run_dir = run.path
    csv_file = run.csv
    ctx = rclpy.Context()
    try:
        # The launcher handles Ctrl-C itself (stop the graph, write the run folder).
        rclpy.init(context=ctx, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("flight_recorder", context=ctx, namespace=a.namespace or None)
        ex = make_executor(ctx)
    except Exception as e:   # noqa: BLE001 (rcl's refusals: a start-up error, nothing flew)
        run.remove()
        if a.domain_id is None:
            release_domain_id(domain)
        print(f"fly: cannot start ROS: {(str(e).strip() or type(e).__name__).splitlines()[0]}",
              file=sys.stderr)
        return 2
    spin = None
    procs = []
    priority = None
    rec = graph_rec = None
    t_start = time.monotonic()
    t_first = None
    status = "aborted"
    message = ""
    died = None
    bug = None
    rss_start = None
    cpu_first = {}
    chunks, taken_ns = [], 0

    def take(before_ns=None):
        rows = rec.take_rows(before_ns)
        if len(rows) and csv_file.append(rows):
            chunks.append(rows)
    try:
        # Recording: the MCAP recorder's subscriptions feed the flight table too (one
        # delivery per message to this process, not two).
        rec = FlightRecorder(node, subscribe=not a.record)
        from quad_core.contract import publishers
        graph_rec = (GraphRecorder(node, run_dir / "flight.mcap", a.namespace, taps=rec.tap,
                                   period_ns=period_ns if lockstep else 0,
                                   publishers=publishers(a.position, a.attitude))
                     if a.record else None)
        if lockstep:
            # The plant runs at most RECORD_WINDOW steps ahead of what is recorded.
            settled = graph_rec.settled_ns if graph_rec is not None else \
                (lambda: rec.held_ns(period_ns))
            ack = RecordAck(node, settled, every_ns=period_ns)
            node.create_timer(ACK_PERIOD, ack.update)
        ex.add_node(node)
        from quad_core.node_tools import spin as spin_until_shutdown
        spin = threading.Thread(target=spin_until_shutdown, args=(ex, ctx), daemon=True)
        spin.start()

        say(f"fly: config {a.config}, loops {a.position} + {a.attitude}, "
            f"ROS_DOMAIN_ID={domain}, run folder {run_dir}")
        # Real time: the nodes are the vehicle's loop and run before other work on the
        # machine (SCHED_FIFO where the system permits it, else nice -10, else as they are;
        # the nodes block on DDS between steps, so a moderate FIFO priority leaves the
        # machine its CPUs).
        for pkg, exe, args in specs:
            procs.append(Process(pkg, exe, args, env, run_dir / "logs",
                                 nice=0 if lockstep else REALTIME_NICE,
                                 realtime_priority=0 if lockstep else REALTIME_FIFO))
        priority = None if lockstep else scheduling_report(procs, REALTIME_FIFO,
                                                           REALTIME_NICE)
        from std_srvs.srv import Trigger
        reset = node.create_client(Trigger, "plant/reset")
        started = False
        last_print = 0.0
        graph_up = None      # when the graph was connected (the recording may lag behind)
        warned = False
        last_flush = t_start
        while True:
            time.sleep(0.05)
            now = time.monotonic()
            st = dict(rec.status)
            if not started and rec.connected() and reset.service_is_ready():
                graph_up = graph_up or now
                lagging = graph_rec.missing() if graph_rec is not None else []
                if lagging and now - graph_up > 10.0 and not warned:
                    # The flight table comes through the same subscriptions: wait on.
                    say(f"fly: still waiting for {', '.join(lagging)} to be recorded (10 s)")
                    warned = True
                if not lagging:
                    reset.call_async(Trigger.Request())
                    started = now
            elif started and t_first is None and now - started > 5.0:
                started = False      # the request or its answer got lost: ask again
            if t_first is None and rec.last_stamp >= 0:
                t_first = now
                cpu_first = _cpu(procs)
            if rss_start is None and _sim_time(st) >= RSS_WARMUP_S:
                rss_start = _rss(procs)
            if graph_rec is not None and lockstep:
                held = graph_rec.settled_ns()
            elif lockstep:
                # No MCAP recorder: the table's own subscriptions ask for what they miss.
                rec.repair_behind(period_ns)
                held = rec.held_ns(period_ns)
            else:
                held = rec.settled_ns()
            settled = min(rec.last_stamp - TAKE_EVERY_NS, held)
            if settled - taken_ns > TAKE_EVERY_NS:
                # Hand the rows over as the flight goes, into flight.csv (the last second
                # stays behind, and so does every stamp a topic has not passed yet).
                taken_ns = settled
                take(taken_ns)
            if now - last_flush > 1.0:
                if graph_rec is not None:
                    graph_rec.flush()
                run.check_still_there()
                last_flush = now
            if run.error(graph_rec) is not None:
                status, message = run.outcome(graph_rec)
                break
            if st.get("outcome") in FINAL:
                status, message = st["outcome"], st.get("message", "")
                break
            dead = [p for p in procs if not p.alive()]
            if dead:
                died = dead[0]
                status, message = NODE_DIED, f"{died.name} exited with {died.proc.returncode}"
                break
            if now - t_start > a.timeout:
                status, message = TIMEOUT, f"no end within {a.timeout} s"
                break
            if now - last_print > 5.0 and t_first is not None:
                last_print = now
                sim = _sim_time(st)
                say(f"  t = {sim:7.2f} s simulated, {now - t_first:6.1f} s wall, "
                    f"real-time factor {sim / max(1e-9, now - t_first):5.1f}")
    except KeyboardInterrupt:
        status, message = "aborted", "Ctrl-C"
        say("fly: Ctrl-C, stopping the graph")
    except OSError as e:
        if disk_problem(e) is None:
            bug, status, message = e, "aborted", f"launcher error: {e!r}"
        else:                # e.g. the node logs' folder could not be made
            run.fail(e)
            status, message = run.outcome(graph_rec)
    except Exception as e:   # noqa: BLE001 (a bug: the graph is stopped, then it is raised)
        bug, status, message = e, "aborted", f"launcher error: {e!r}"
    t_end = time.monotonic()
    codes = {}
    try:
        if run.error(graph_rec) is None and rec is not None and bug is None:
            # Let the recorder drain its queues up to the final state before stopping the
            # nodes.
            final_ns = int(round(float(rec.status.get("sim_time", "0")) * 1e9))
            deadline = time.monotonic() + (15.0 if lockstep else 5.0)   # time for replays
            while not (rec.complete(final_ns)
                       and (graph_rec is None or graph_rec.complete(final_ns))
                       and (graph_rec is not None or not lockstep
                            or rec.held_ns(period_ns) >= final_ns)) \
                    and time.monotonic() < deadline and run.error(graph_rec) is None:
                if graph_rec is None and lockstep:
                    rec.repair_behind(period_ns)
                time.sleep(0.02)
    except KeyboardInterrupt:
        pass
    finally:
        rss_end = _rss(procs)
        cpu_end = _cpu(procs)
        codes = stop_all(procs)
        # The spin thread ends with the context; no exception may leave it running (the
        # interpreter's exit would destroy the executor under it: "terminate called").
        rclpy.shutdown(context=ctx)
        if spin is not None:
            spin.join(timeout=5.0)
        ex.shutdown(timeout_sec=1.0)
    recording = graph_rec.close() if graph_rec is not None else {}
    stamp_counts = graph_rec.stamp_counts() if graph_rec is not None else {}
    if a.domain_id is None:
        release_domain_id(domain)

    if rec is not None and run.error(graph_rec) is None:
        take()
    csv_file.close()
    run.check_still_there()
    if run.error(graph_rec) is not None and (status in FINAL or status == TIMEOUT):
        status, message = run.outcome(graph_rec)
    table = np.concatenate(chunks) if chunks else np.zeros((0, len(COLUMNS)))
    plant = dict(rec.status) if rec is not None else {}
    wall = (t_end - t_first) if t_first else math.nan
    summary = summarize(table)
    steps = int(plant.get("steps", 0))
    sim_time = steps * period_ns * 1e-9          # what the plant flew, from its status
    record = check_record(table, steps, period_ns, stamp_counts, lockstep and
                          int(plant.get("episode", "0") or 0) > 0)
    record["foreign_publishers_seen"] = plant.get("foreign_publishers_seen", "")
    record["refused_by_recorder"] = rec.refused() if rec is not None else {}
    record["table_conflicts"] = rec.conflicts if rec is not None else 0
    flight_status = status
    if status == "finished" and not record["complete"]:
        status = RECORD_INCOMPLETE
        message = record["problem"]
    elif status == "finished" and summary.get("far_off"):
        status = FAR_OFF
        message = (f"finished {summary['final_position_error_m']:.2f} m off the reference "
                   f"(more than {FAR_OFF_M} m at the end)")
    summary.update({
        "config": a.config, "position_loop": a.position, "attitude_loop": a.attitude,
        "exit_status": status, "flight_outcome": flight_status,
        "message": message, "wall_time_s": wall, "sim_time_s": sim_time,
        "steps": steps, "real_time_factor": sim_time / wall if wall else math.nan,
        "control_period_s": period_ns * 1e-9,
        "saturated_steps": int(plant.get("saturated_steps", 0)),
        "plant_refused_inputs": int(plant.get("refused_inputs", 0)),
        "plant_refused": plant.get("refused", ""),
        "resent_ticks": int(plant.get("resent_ticks", 0)),
        "held_for_foreign_publishers_s": float(plant.get("foreign_held_s", 0.0)),
        "record": record,
        "node_exit_codes": codes, "ros_domain_id": domain, "gains_file": a.gains,
        "overrides": overrides, **recording,
        # MiB per process after RSS_WARMUP_S of simulated flight and at the end
        "rss_mb": {k: {"start": (rss_start or {}).get(k, math.nan), "end": v}
                   for k, v in rss_end.items()},
        # CPU s per process from the first step to the end (2 cores: the graph is CPU-bound
        # when their sum per step nears twice the wall time per step)
        "cpu_s": {k: v - cpu_first.get(k, math.nan) for k, v in cpu_end.items()}})
    if not lockstep:
        summary["deadlines"] = {k: _num(plant.get(k)) for k in DEADLINE_KEYS}
        summary["failsafe_steps"] = int(plant.get("failsafe_steps", 0))
        summary["realtime_priority"] = priority
    if steps > 0:
        summary["cpu_ms_per_step"] = sum(summary["cpu_s"].values()) * 1e3 / steps
    if run.error(graph_rec) is not None:
        record.update(complete=False, problem=message, kept=run.kept(recording))
    run.write_summary(summary)
    status, message = summary["exit_status"], summary["message"]
    if run.error(graph_rec) is None and not a.no_plots and len(table) > 1:
        from quad_bringup.plots import plot_flight
        try:
            plot_flight(table, run_dir, f"({a.config}, {a.position} + {a.attitude})")
        except OSError as e:
            if disk_problem(e) is None:
                raise
            e.filename = e.filename or str(run_dir / "fig*.png")
            # A figure cut short is no figure: they are all redrawn by ./quad plot RUN. The
            # record itself (flight.csv, flight.mcap) is whole.
            run.fail(e)
            for f in run_dir.glob("fig*.png"):
                try:
                    f.unlink()
                except OSError:
                    pass
            status, why = run.outcome(graph_rec)
            message = f"the figures could not be written: {why} (./quad plot {run_dir} " \
                      f"draws them)"
            summary.update(exit_status=status, message=message)
            record["kept"] = run.kept(recording)
            run.write_summary(summary)
            status, message = summary["exit_status"], summary["message"]
    run.release()
    if died is not None:
        say(f"fly: {died.name} died; last lines of its log:\n{died.log_tail()}")
    bad_exit = {k: v for k, v in codes.items() if v not in (0,)}
    say(f"fly: {status} {message}")
    if not record["complete"] or run.error(graph_rec) is not None:
        # One line, whatever --quiet says: what the run folder lacks and what it holds.
        head = f"THE RECORD IS INCOMPLETE: {record['problem']}" if not record["complete"] \
            else f"{status}: {message}"
        kept = f"; kept: {run.kept(recording)}" if run.error(graph_rec) is not None else ""
        kept += f"; {run.summary_problem}" if run.summary_problem else \
            ("; summary.json written" if kept else "")
        print(f"fly: {head}{kept}", file=sys.stderr, flush=True)
    if "max_abs_err_x" in summary:
        say("fly: max |error| after 5 s: x {max_abs_err_x:.4f} m, y {max_abs_err_y:.4f} m, "
            "z {max_abs_err_z:.4f} m; max tilt {max_tilt_deg:.1f} deg; "
            "real-time factor {real_time_factor:.1f}".format(**summary))
    if bad_exit:
        say(f"fly: nodes that did not exit cleanly: {bad_exit}")
    if bug is not None:
        raise bug
    print(run_dir)
    return 0 if status == "finished" and not bad_exit else 1


# What fly decides itself, beside the plant's outcomes (FINAL) and the disk's (DISK_FULL,
# DISK_ERROR in quad_bringup.runfolder): a node died, the flight took longer than
# --timeout, the run folder lacks steps, the flight ended far off the reference.
NODE_DIED, TIMEOUT, RECORD_INCOMPLETE, FAR_OFF = (
    "node_died", "timeout", "record_incomplete", "far_off")


DEADLINE_KEYS = ("command_latency_ms_p50", "command_latency_ms_p99", "command_latency_ms_max",
                 "late_steps", "missed_states", "max_loop_gap_ms", "waiting_steps")


def _num(v):
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return int(f) if f.is_integer() and abs(f) < 2**53 else f


def check_record(table, steps: int, period_ns: int, stamp_counts: dict,
                 lockstep: bool) -> dict:
    """Does the run folder hold every step the plant flew? In lockstep it must: one row per
    step (t = 0, dt, ..., steps dt) with no empty cell, and every recorded lockstep topic a
    message for each step. A real-time flight records what crossed the graph (a late
    command is not a lost one), so only the rows are counted there."""
    out = {"rows": int(len(table)), "expected_rows": steps + 1, "complete": True,
           "problem": ""}
    if not lockstep:
        return out
    problems = []
    if len(table) != steps + 1:
        problems.append(f"flight.csv has {len(table)} of {steps + 1} steps")
    if len(table):
        k = np.rint(table[:, 0] * 1e9 / period_ns)
        gaps = int(np.count_nonzero(np.diff(k) != 1))
        if gaps or k[0] != 0:
            problems.append(f"{gaps} gaps in the steps of flight.csv")
        empty = int(np.count_nonzero(np.isnan(table).any(axis=1)))
        if empty:
            problems.append(f"{empty} rows with empty cells")
        out["missing_steps"] = int(steps + 1 - len(np.unique(k)))
    short = {t: n for t, n in stamp_counts.items() if n < steps + 1}
    if short:
        problems.append("flight.mcap lacks steps of " + ", ".join(
            f"{t} ({n} of {steps + 1})" for t, n in sorted(short.items())))
    out["mcap_stamps"] = stamp_counts
    if problems:
        out.update(complete=False, problem="; ".join(problems))
    return out


def preflight(a):
    """Everything about the command line that can be wrong, before anything starts:
    returns (overrides, the plant's values, node specs); LookupError / ValueError with
    the reason otherwise."""
    from quad_bringup.preflight import check_domain_id, check_namespace, merged_values
    nodes = graph_nodes(a.position, a.attitude)
    overrides = parse_overrides(a.set, nodes)
    if a.duration is not None:
        overrides.setdefault("plant", {})["duration"] = repr(float(a.duration))
    # The plant waits until the recorder is connected, so the run folder has the whole flight.
    overrides.setdefault("plant", {}).setdefault("autostart", "false")
    if a.mode:
        overrides.setdefault("plant", {})["mode"] = a.mode
    a.namespace = check_namespace(a.namespace)
    if a.domain_id is not None:
        check_domain_id(a.domain_id)
    if a.name is not None:
        check_name(a.name)
    # What the graph's processes (and this one's rclpy) will be given: fly sets
    # ROS_DOMAIN_ID itself (--domain-id or a free one), so the environment's is not used.
    check_ros_environment(graph_env(a.domain_id if a.domain_id is not None else 0))
    gains = {node: gains_files(a.gains, node) for _, _, node in nodes}
    values = {node: merged_values(node, a.config, gains[node], overrides.get(node))
              for _, _, node in nodes}
    if a.gains and not any(gains.values()):
        raise ValueError(f"--gains {a.gains}: the file has no entry for "
                         f"{nodes[2][2]} or {nodes[3][2]} (nor /** for the position loop)")
    # Each -p value as the type the node declares (a "16" for a double is sent as 16.0:
    # rcl would read it as an integer, and the node would refuse it).
    for node, given in overrides.items():
        for k in given:
            given[k] = rcl_text(values[node][k])
    plant = values["plant"]
    if plant["mode"] == "lockstep" and "record_window" not in overrides["plant"]:
        overrides["plant"]["record_window"] = str(RECORD_WINDOW)
        plant["record_window"] = RECORD_WINDOW
    return overrides, plant, node_specs(a.config, a.gains, overrides, a.namespace, nodes)


def rcl_text(v) -> str:
    """A parameter value as a ``-p name:=value`` text rcl reads back as the same type."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(rcl_text(x) if not isinstance(x, str) else json.dumps(x)
                               for x in v) + "]"
    if isinstance(v, str):
        import yaml
        try:
            plain = isinstance(yaml.safe_load(v), str)
        except yaml.YAMLError:
            plain = False
        return v if plain else json.dumps(v)
    return repr(v)


RSS_WARMUP_S = 10.0      # s of simulated flight before the "start" memory sample
TAKE_EVERY_NS = 1_000_000_000     # the flight table is taken from the recorder every 1 s


def _sim_time(status: dict) -> float:
    """Simulated time into the episode, from the plant's status (NaN before the first)."""
    return float(status.get("sim_time", "nan")) - float(status.get("episode_start", 0.0))


def _cpu(procs) -> dict:
    out = {p.name: p.cpu_s() for p in procs}
    out["launcher"] = cpu_s()
    return out


def _rss(procs) -> dict:
    out = {p.name: p.rss_mb() for p in procs}
    out["launcher"] = rss_mb()
    return out


if __name__ == "__main__":
    raise SystemExit(main())

"""``fly``: start the whole node graph, fly one episode, write a run folder.

    fly [--config tuned|paper|FILE-PREFIX] [--duration S] [--gains PARAMS.yaml] ...

Starts plant, reference, a position loop (--position, the study's backstepping by default)
and an attitude loop (--attitude, the study's LPV-MPC by default) as separate processes
(what ``ros2 run`` would start; with --compose, all in one ``quad_bringup container``
process and executor) with ``share/<pkg>/config/<config>.yaml``, in a ROS domain of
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
from collections.abc import Callable
from dataclasses import dataclass, field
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

from quad_bringup.graph import (NODES, cpu_s, gains_files, graph_env, graph_nodes,
                                node_args, pick_domain_id, release_domain_id, rss_mb,
                                scheduling_report, spawn_graph, stop_all)
from quad_core.contract import ATTITUDE_LOOP, DEFAULT_LOOPS, POSITION_LOOP, loop_names
from quad_core.dds import DDS_PROFILE_VAR
from quad_core.environment import check_ros_environment
from quad_core.lockstep import ENDED

FINAL = ENDED            # the plant's outcomes that end a flight (quad_core.lockstep)
RECORD_WINDOW = 200      # steps the plant may run ahead of the recorder (lockstep)
REALTIME_NICE = -10      # scheduling priority of the nodes in real-time mode
REALTIME_FIFO = 10       # SCHED_FIFO priority before that (1..99; kernel IRQ threads run at 50)
ACK_PERIOD = 0.02        # s (wall) between the recorder's acknowledgements
RSS_WARMUP_S = 10.0      # s of simulated flight before the "start" memory sample
TAKE_EVERY_NS = 1_000_000_000     # the flight table is taken from the recorder every 1 s

# What fly decides itself, beside the plant's outcomes (FINAL) and the disk's (DISK_FULL,
# DISK_ERROR in quad_bringup.runfolder): a node died, the flight took longer than
# --timeout, the run folder lacks steps, the flight ended far off the reference.
NODE_DIED, TIMEOUT, RECORD_INCOMPLETE, FAR_OFF = (
    "node_died", "timeout", "record_incomplete", "far_off")
DEADLINE_KEYS = ("command_latency_ms_p50", "command_latency_ms_p99", "command_latency_ms_max",
                 "late_steps", "missed_states", "max_loop_gap_ms", "waiting_steps")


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


def _parser() -> OneLineParser:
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
    ap.add_argument("--compose", action="store_true",
                    help="run the nodes in one process and one executor (quad_bringup "
                         "container) instead of one process each; same flight, faster")
    ap.add_argument("--quiet", action="store_true")
    return ap


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    try:
        overrides, plant_values, specs = preflight(a)
    except (LookupError, ValueError) as e:
        print(f"fly: {e}", file=sys.stderr)
        return 2
    flight = Flight.plan(a, overrides, plant_values, specs)
    if not flight.create_run_folder():
        return 2
    flight.set_environment()
    if not flight.start_ros():
        return 2
    flight.fly()
    flight.drain_and_stop()
    flight.close_record()
    flight.write_summary()
    flight.draw_plots()
    return flight.report()


def _terminate(signum, frame):
    raise KeyboardInterrupt


@dataclass
class Flight:
    """One ``fly``: what its steps share, from the command line to the console report."""
    a: argparse.Namespace
    overrides: dict
    specs: list
    lockstep: bool
    period_ns: int
    domain: int
    say: Callable
    run: RunFolder | None = None
    env: dict = field(default_factory=dict)
    # ROS
    ctx: object = None
    node: object = None
    ex: object = None
    spin: threading.Thread | None = None
    # the flight
    procs: list = field(default_factory=list)
    priority: object = None
    rec: object = None
    graph_rec: object = None
    t_start: float = 0.0
    t_first: float | None = None
    t_end: float = 0.0
    status: str = "aborted"
    message: str = ""
    died: object = None
    bug: BaseException | None = None
    rss_start: dict | None = None
    cpu_first: dict = field(default_factory=dict)
    chunks: list = field(default_factory=list)
    taken_ns: int = 0
    # supervision of the flight loop
    reset: object = None
    reset_at: float | None = None     # when the plant was asked to start (None: not yet)
    last_print: float = 0.0
    graph_up: float | None = None     # when the graph was connected (the recording may lag)
    warned: bool = False
    last_flush: float = 0.0
    # after the flight
    codes: dict = field(default_factory=dict)
    rss_end: dict = field(default_factory=dict)
    cpu_end: dict = field(default_factory=dict)
    recording: dict = field(default_factory=dict)
    stamp_counts: dict = field(default_factory=dict)
    table: object = None
    plant: dict = field(default_factory=dict)
    record: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)

    @classmethod
    def plan(cls, a, overrides: dict, plant_values: dict, specs: list) -> "Flight":
        """The flight the checked command line asks for (a free domain id unless given)."""
        say = (lambda *x: None) if a.quiet else \
            (lambda *x: print(*x, file=sys.stderr, flush=True))
        return cls(a=a, overrides=overrides, specs=specs,
                   lockstep=plant_values["mode"] == "lockstep",
                   period_ns=int(round(plant_values["control_period"] * 1e9)),
                   domain=a.domain_id if a.domain_id is not None else pick_domain_id(),
                   say=say)

    def _release_domain(self) -> None:
        if self.a.domain_id is None:
            release_domain_id(self.domain)

    def create_run_folder(self) -> bool:
        """The run folder; False (after one line on stderr) when it cannot be made."""
        a = self.a
        try:
            pair = "" if (a.position, a.attitude) == (DEFAULT_LOOPS[POSITION_LOOP],
                                                       DEFAULT_LOOPS[ATTITUDE_LOOP]) else \
                f"-{a.position}-{a.attitude}"
            self.run = RunFolder.create(a.runs_dir, a.name, Path(a.config).stem + pair, {
                "config": a.config, "position_loop": a.position, "attitude_loop": a.attitude,
                "ros_domain_id": self.domain, "overrides": self.overrides,
                "gains_file": a.gains,
                "started": dt.datetime.now().isoformat(timespec="seconds")})
        except OSError as e:
            self._release_domain()
            if isinstance(e, FileExistsError):
                print(f"fly: run folder {Path(a.runs_dir) / a.name} exists already; pick "
                      f"another --name", file=sys.stderr)
            else:
                print(f"fly: cannot write the run folder under {a.runs_dir}: "
                      f"{e.strerror or e}", file=sys.stderr)
            return False
        return True

    def set_environment(self) -> None:
        """The graph's environment for this process's rclpy too; SIGTERM acts as Ctrl-C."""
        self.env = graph_env(self.domain)
        os.environ.update({k: self.env[k] for k in (
            "ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION",
            DDS_PROFILE_VAR) if k in self.env})
        import rclpy  # noqa: F401 (imported once the environment is set)
        from quad_core.node_tools import make_executor  # noqa: F401
        from quad_bringup.recorder import FlightRecorder  # noqa: F401
        from quad_bringup.metrics import summarize  # noqa: F401
        from rclpy.signals import SignalHandlerOptions  # noqa: F401
        signal.signal(signal.SIGTERM, _terminate)

    def start_ros(self) -> bool:
        """rclpy, the recorder's node and its executor; False (the run folder removed, one
        line on stderr) when rcl refuses."""
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        from quad_core.node_tools import make_executor
        self.ctx = rclpy.Context()
        try:
            # The launcher handles Ctrl-C itself (stop the graph, write the run folder).
            rclpy.init(context=self.ctx, domain_id=self.domain,
                       signal_handler_options=SignalHandlerOptions.NO)
            self.node = rclpy.create_node("flight_recorder", context=self.ctx,
                                          namespace=self.a.namespace or None)
            self.ex = make_executor(self.ctx)
        except Exception as e:   # noqa: BLE001 (rcl's refusals: a start-up error, nothing flew)
            self.run.remove()
            self._release_domain()
            print(f"fly: cannot start ROS: "
                  f"{(str(e).strip() or type(e).__name__).splitlines()[0]}", file=sys.stderr)
            return False
        self.t_start = time.monotonic()
        return True

    def fly(self) -> None:
        """Record, start the nodes and supervise the flight until it ends; an exception ends
        it too (a bug is kept in ``bug``, raised once the graph is stopped)."""
        try:
            self._start_recording()
            self._spawn_nodes()
            self._supervise()
        except KeyboardInterrupt:
            self.status, self.message = "aborted", "Ctrl-C"
            self.say("fly: Ctrl-C, stopping the graph")
        except OSError as e:
            if disk_problem(e) is None:
                self.bug, self.status, self.message = e, "aborted", f"launcher error: {e!r}"
            else:                # e.g. the node logs' folder could not be made
                self.run.fail(e)
                self.status, self.message = self.run.outcome(self.graph_rec)
        except Exception as e:   # noqa: BLE001 (a bug: the graph is stopped, then it is raised)
            self.bug, self.status, self.message = e, "aborted", f"launcher error: {e!r}"
        self.t_end = time.monotonic()

    def _take(self, before_ns=None) -> None:
        rows = self.rec.take_rows(before_ns)
        if len(rows) and self.run.csv.append(rows):
            self.chunks.append(rows)

    def _start_recording(self) -> None:
        # Recording: the MCAP recorder's subscriptions feed the flight table too (one
        # delivery per message to this process, not two).
        from quad_bringup.recorder import FlightRecorder, GraphRecorder, RecordAck
        a, node, period_ns = self.a, self.node, self.period_ns
        self.rec = rec = FlightRecorder(node, subscribe=not a.record)
        from quad_core.contract import publishers
        self.graph_rec = (GraphRecorder(node, self.run.path / "flight.mcap", a.namespace,
                                        taps=rec.tap, period_ns=period_ns if self.lockstep else 0,
                                        publishers=publishers(a.position, a.attitude))
                          if a.record else None)
        if self.lockstep:
            # The plant runs at most RECORD_WINDOW steps ahead of what is recorded.
            settled = self.graph_rec.settled_ns if self.graph_rec is not None else \
                (lambda: rec.held_ns(period_ns))
            ack = RecordAck(node, settled, every_ns=period_ns)
            node.create_timer(ACK_PERIOD, ack.update)
        self.ex.add_node(node)
        from quad_core.node_tools import spin as spin_until_shutdown
        self.spin = threading.Thread(target=spin_until_shutdown, args=(self.ex, self.ctx),
                                     daemon=True)
        self.spin.start()

    def _spawn_nodes(self) -> None:
        a = self.a
        self.say(f"fly: config {a.config}, loops {a.position} + {a.attitude}, "
                 f"ROS_DOMAIN_ID={self.domain}, run folder {self.run.path}")
        # Real time: the nodes are the vehicle's loop and run before other work on the
        # machine (SCHED_FIFO where the system permits it, else nice -10, else as they are;
        # the nodes block on DDS between steps, so a moderate FIFO priority leaves the
        # machine its CPUs).
        self.procs += spawn_graph(self.specs, self.env, self.run.path / "logs", a.compose,
                                  nice=0 if self.lockstep else REALTIME_NICE,
                                  realtime_priority=0 if self.lockstep else REALTIME_FIFO)
        self.priority = None if self.lockstep else scheduling_report(
            self.procs, REALTIME_FIFO, REALTIME_NICE)

    def _supervise(self) -> None:
        """The flight loop: start the plant once everything is recorded, hand the rows over
        as they settle, and stop at the first reason to (``_ended``)."""
        from std_srvs.srv import Trigger
        self.reset = self.node.create_client(Trigger, "plant/reset")
        self.last_flush = self.t_start
        while True:
            time.sleep(0.05)
            now = time.monotonic()
            st = dict(self.rec.status)
            self._ask_to_start(now)
            self._note_progress(now, st)
            self._take_settled()
            self._flush(now)
            if self._ended(now, st):
                break
            self._print_progress(now, st)

    def _ask_to_start(self, now: float) -> None:
        from std_srvs.srv import Trigger
        if self.reset_at is None and self.rec.connected() and self.reset.service_is_ready():
            self.graph_up = self.graph_up or now
            lagging = self.graph_rec.missing() if self.graph_rec is not None else []
            if lagging and now - self.graph_up > 10.0 and not self.warned:
                # The flight table comes through the same subscriptions: wait on.
                self.say(f"fly: still waiting for {', '.join(lagging)} to be recorded (10 s)")
                self.warned = True
            if not lagging:
                self.reset.call_async(Trigger.Request())
                self.reset_at = now
        elif self.reset_at is not None and self.t_first is None and now - self.reset_at > 5.0:
            self.reset_at = None      # the request or its answer got lost: ask again

    def _note_progress(self, now: float, st: dict) -> None:
        if self.t_first is None and self.rec.last_stamp >= 0:
            self.t_first = now
            self.cpu_first = _cpu(self.procs)
        if self.rss_start is None and _sim_time(st) >= RSS_WARMUP_S:
            self.rss_start = _rss(self.procs)

    def _take_settled(self) -> None:
        rec = self.rec
        if self.graph_rec is not None and self.lockstep:
            held = self.graph_rec.settled_ns()
        elif self.lockstep:
            # No MCAP recorder: the table's own subscriptions ask for what they miss.
            rec.repair_behind(self.period_ns)
            held = rec.held_ns(self.period_ns)
        else:
            held = rec.settled_ns()
        settled = min(rec.last_stamp - TAKE_EVERY_NS, held)
        if settled - self.taken_ns > TAKE_EVERY_NS:
            # Hand the rows over as the flight goes, into flight.csv (the last second
            # stays behind, and so does every stamp a topic has not passed yet).
            self.taken_ns = settled
            self._take(self.taken_ns)

    def _flush(self, now: float) -> None:
        if now - self.last_flush > 1.0:
            if self.graph_rec is not None:
                self.graph_rec.flush()
            self.run.check_still_there()
            self.last_flush = now

    def _ended(self, now: float, st: dict) -> bool:
        """Whether the flight is over (the disk, the plant, a dead node, the timeout), with
        ``status`` and ``message`` saying why."""
        if self.run.error(self.graph_rec) is not None:
            self.status, self.message = self.run.outcome(self.graph_rec)
            return True
        if st.get("outcome") in FINAL:
            self.status, self.message = st["outcome"], st.get("message", "")
            return True
        dead = [p for p in self.procs if not p.alive()]
        if dead:
            self.died = died = dead[0]
            self.status = NODE_DIED
            self.message = died.exit_message()
            return True
        if now - self.t_start > self.a.timeout:
            self.status, self.message = TIMEOUT, f"no end within {self.a.timeout} s"
            return True
        return False

    def _print_progress(self, now: float, st: dict) -> None:
        if now - self.last_print > 5.0 and self.t_first is not None:
            self.last_print = now
            sim = _sim_time(st)
            self.say(f"  t = {sim:7.2f} s simulated, {now - self.t_first:6.1f} s wall, "
                     f"real-time factor {sim / max(1e-9, now - self.t_first):5.1f}")

    def drain_and_stop(self) -> None:
        """Let the recorder drain (unless the disk failed or a bug ended the flight), then
        stop the nodes and rclpy whatever happens."""
        import rclpy
        try:
            if self.run.error(self.graph_rec) is None and self.rec is not None \
                    and self.bug is None:
                self._drain()
        except KeyboardInterrupt:
            pass
        finally:
            self.rss_end = _rss(self.procs)
            self.cpu_end = _cpu(self.procs)
            self.codes = stop_all(self.procs)
            # The spin thread ends with the context; no exception may leave it running (the
            # interpreter's exit would destroy the executor under it: "terminate called").
            rclpy.shutdown(context=self.ctx)
            if self.spin is not None:
                self.spin.join(timeout=5.0)
            self.ex.shutdown(timeout_sec=1.0)

    def _drain(self) -> None:
        # Let the recorder drain its queues up to the final state before stopping the
        # nodes.
        rec, graph_rec, lockstep, period_ns = (self.rec, self.graph_rec, self.lockstep,
                                               self.period_ns)
        final_ns = int(round(float(rec.status.get("sim_time", "0")) * 1e9))
        deadline = time.monotonic() + (15.0 if lockstep else 5.0)   # time for replays
        while not (rec.complete(final_ns)
                   and (graph_rec is None or graph_rec.complete(final_ns))
                   and (graph_rec is not None or not lockstep
                        or rec.held_ns(period_ns) >= final_ns)) \
                and time.monotonic() < deadline and self.run.error(graph_rec) is None:
            if graph_rec is None and lockstep:
                rec.repair_behind(period_ns)
            time.sleep(0.02)

    def close_record(self) -> None:
        """Close flight.mcap and flight.csv (the last rows in), give the domain id back; a
        disk error found now overrides the plant's outcome or the timeout."""
        run, graph_rec = self.run, self.graph_rec
        self.recording = graph_rec.close() if graph_rec is not None else {}
        self.stamp_counts = graph_rec.stamp_counts() if graph_rec is not None else {}
        self._release_domain()
        if self.rec is not None and run.error(graph_rec) is None:
            self._take()
        run.csv.close()
        run.check_still_there()
        if run.error(graph_rec) is not None and (self.status in FINAL
                                                 or self.status == TIMEOUT):
            self.status, self.message = run.outcome(graph_rec)

    def write_summary(self) -> None:
        """summary.json: the metrics, the record's check and fly's verdict on the flight."""
        from quad_bringup.metrics import summarize
        rec = self.rec
        self.table = np.concatenate(self.chunks) if self.chunks else \
            np.zeros((0, len(COLUMNS)))
        self.plant = plant = dict(rec.status) if rec is not None else {}
        self.summary = summarize(self.table)
        steps = int(plant.get("steps", 0))
        self.record = record = check_record(
            self.table, steps, self.period_ns, self.stamp_counts,
            self.lockstep and int(plant.get("episode", "0") or 0) > 0)
        record["foreign_publishers_seen"] = plant.get("foreign_publishers_seen", "")
        record["refused_by_recorder"] = rec.refused() if rec is not None else {}
        record["table_conflicts"] = rec.conflicts if rec is not None else 0
        flight_status = self.status
        self._judge()
        self.summary.update(self._summary_fields(flight_status, steps))
        if not self.lockstep:
            self.summary["deadlines"] = {k: _num(plant.get(k)) for k in DEADLINE_KEYS}
            self.summary["failsafe_steps"] = int(plant.get("failsafe_steps", 0))
            self.summary["realtime_priority"] = self.priority
        if steps > 0:
            self.summary["cpu_ms_per_step"] = sum(self.summary["cpu_s"].values()) * 1e3 / steps
        if self.run.error(self.graph_rec) is not None:
            record.update(complete=False, problem=self.message,
                          kept=self.run.kept(self.recording))
        self.run.write_summary(self.summary)
        self.status, self.message = self.summary["exit_status"], self.summary["message"]

    def _judge(self) -> None:
        """A finished flight is not a success when its record lacks steps or it ended far
        off the reference."""
        if self.status == "finished" and not self.record["complete"]:
            self.status = RECORD_INCOMPLETE
            self.message = self.record["problem"]
        elif self.status == "finished" and self.summary.get("far_off"):
            self.status = FAR_OFF
            self.message = (f"finished {self.summary['final_position_error_m']:.2f} m off the "
                            f"reference (more than {FAR_OFF_M} m at the end)")

    def _summary_fields(self, flight_status: str, steps: int) -> dict:
        a, plant, period_ns = self.a, self.plant, self.period_ns
        wall = (self.t_end - self.t_first) if self.t_first else math.nan
        sim_time = steps * period_ns * 1e-9          # what the plant flew, from its status
        return {
            "config": a.config, "position_loop": a.position, "attitude_loop": a.attitude,
            "exit_status": self.status, "flight_outcome": flight_status,
            "message": self.message, "wall_time_s": wall, "sim_time_s": sim_time,
            "steps": steps, "real_time_factor": sim_time / wall if wall else math.nan,
            "control_period_s": period_ns * 1e-9,
            "saturated_steps": int(plant.get("saturated_steps", 0)),
            "plant_refused_inputs": int(plant.get("refused_inputs", 0)),
            "plant_refused": plant.get("refused", ""),
            "resent_ticks": int(plant.get("resent_ticks", 0)),
            "held_for_foreign_publishers_s": float(plant.get("foreign_held_s", 0.0)),
            "record": self.record,
            "node_exit_codes": self.codes, "ros_domain_id": self.domain,
            "gains_file": a.gains, "overrides": self.overrides, **self.recording,
            # MiB per process after RSS_WARMUP_S of simulated flight and at the end
            "rss_mb": {k: {"start": (self.rss_start or {}).get(k, math.nan), "end": v}
                       for k, v in self.rss_end.items()},
            # CPU s per process from the first step to the end (2 cores: the graph is
            # CPU-bound when their sum per step nears twice the wall time per step)
            "cpu_s": {k: v - self.cpu_first.get(k, math.nan)
                      for k, v in self.cpu_end.items()}}

    def draw_plots(self) -> None:
        """The figures (not with --no-plots, a failed disk or fewer than two rows); a disk
        that refuses them changes the outcome and summary.json says so."""
        run, run_dir, a = self.run, self.run.path, self.a
        if run.error(self.graph_rec) is None and not a.no_plots and len(self.table) > 1:
            from quad_bringup.plots import plot_flight
            try:
                plot_flight(self.table, run_dir, f"({a.config}, {a.position} + {a.attitude})")
            except OSError as e:
                if disk_problem(e) is None:
                    raise
                e.filename = e.filename or str(run_dir / "fig*.png")
                self._figures_failed(e)
        run.release()

    def _figures_failed(self, e: OSError) -> None:
        # A figure cut short is no figure: they are all redrawn by ./quad plot RUN. The
        # record itself (flight.csv, flight.mcap) is whole.
        run, run_dir = self.run, self.run.path
        run.fail(e)
        for f in run_dir.glob("fig*.png"):
            try:
                f.unlink()
            except OSError:
                pass
        status, why = run.outcome(self.graph_rec)
        message = f"the figures could not be written: {why} (./quad plot {run_dir} " \
                  f"draws them)"
        self.summary.update(exit_status=status, message=message)
        self.record["kept"] = run.kept(self.recording)
        run.write_summary(self.summary)
        self.status, self.message = self.summary["exit_status"], self.summary["message"]

    def report(self) -> int:
        """The console report; the exit code (a launcher bug is raised here)."""
        run, say, status, message, record = (self.run, self.say, self.status, self.message,
                                             self.record)
        if self.died is not None:
            say(f"fly: {self.died.name} died; last lines of its log:\n{self.died.log_tail()}")
        bad_exit = {k: v for k, v in self.codes.items() if v not in (0,)}
        say(f"fly: {status} {message}")
        if not record["complete"] or run.error(self.graph_rec) is not None:
            # One line, whatever --quiet says: what the run folder lacks and what it holds.
            head = f"THE RECORD IS INCOMPLETE: {record['problem']}" if not record["complete"] \
                else f"{status}: {message}"
            kept = f"; kept: {run.kept(self.recording)}" \
                if run.error(self.graph_rec) is not None else ""
            kept += f"; {run.summary_problem}" if run.summary_problem else \
                ("; summary.json written" if kept else "")
            print(f"fly: {head}{kept}", file=sys.stderr, flush=True)
        if "max_abs_err_x" in self.summary:
            say("fly: max |error| after 5 s: x {max_abs_err_x:.4f} m, y {max_abs_err_y:.4f} m, "
                "z {max_abs_err_z:.4f} m; max tilt {max_tilt_deg:.1f} deg; "
                "real-time factor {real_time_factor:.1f}".format(**self.summary))
        if bad_exit:
            say(f"fly: nodes that did not exit cleanly: {bad_exit}")
        if self.bug is not None:
            raise self.bug
        print(run.path)
        return 0 if status == "finished" and not bad_exit else 1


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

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
import contextlib
from collections.abc import Callable
from dataclasses import dataclass, field
import datetime as dt
import json
import math
import os
from pathlib import Path
import signal
import sys
import time

from quad_bringup.runfolder import RunFolder, check_name, disk_problem

from quad_bringup.graph import (NODES, gains_files, graph_env, graph_nodes, node_args,
                                pick_domain_id, release_domain_id, stop_all)
from quad_bringup.supervision import TIMEOUT, Patience, Supervisor, cpu, rss
from quad_bringup.verdict import draw_plots, report, write_summary
from quad_core.contract import (ATTITUDE_LOOP, DEFAULT_LOOPS, ESTIMATOR, ESTIMATORS,
                                POSITION_LOOP, loop_names)
from quad_core.dds import DDS_PROFILE_VAR, lease_s
from quad_core.environment import check_ros_environment
from quad_core.lockstep import ABORTED, ENDED, RECORD_WINDOW

# fly's own outcomes: quad_bringup.supervision (NODE_DIED, TIMEOUT, PLANT_SILENT) and
# quad_bringup.verdict (RECORD_INCOMPLETE, FAR_OFF); the disk's: quad_bringup.runfolder.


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
    ap.add_argument("--estimator", choices=ESTIMATORS,
                    help="fly on estimated state: the plant's IMU and motion capture, fused "
                         "by the quad_estimator node (docs/estimator.md) [off: true state]")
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


@contextlib.contextmanager
def _interrupts_held():
    """SIGINT and SIGTERM during the block (on the main thread) are held, then raised as
    KeyboardInterrupt once it is done; an ignored one stays ignored."""
    came: list = []
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s, h in old.items():
        if h not in (signal.SIG_IGN, None):      # an ignored signal stays ignored
            signal.signal(s, lambda *_: came.append(True))
    try:
        yield
    finally:
        for s, h in old.items():
            if h not in (signal.SIG_IGN, None):
                signal.signal(s, h)
    if came:
        raise KeyboardInterrupt


@dataclass
class Flight:
    """One ``fly``: what its steps share, from the command line to the console report.
    The flight loop is quad_bringup.supervision's, the verdict quad_bringup.verdict's."""
    a: argparse.Namespace
    overrides: dict
    specs: list
    lockstep: bool
    period_ns: int
    domain: int
    say: Callable
    plant_values: dict
    run: RunFolder | None = None
    env: dict = field(default_factory=dict)
    # ROS
    ctx: object = None
    node: object = None
    ex: object = None
    spin: object = None              # quad_core.node_tools.SpinThread
    # the flight
    procs: list = field(default_factory=list)
    priority: object = None
    recording: object = None          # quad_bringup.recording.Recording
    t_start: float = 0.0
    t_first: float | None = None
    t_end: float = 0.0
    status: str = ABORTED
    message: str = ""
    died: object = None
    bug: BaseException | None = None
    rss_start: dict | None = None
    cpu_first: dict = field(default_factory=dict)
    chunks: list = field(default_factory=list)
    # after the flight
    codes: dict = field(default_factory=dict)
    rss_end: dict = field(default_factory=dict)
    cpu_end: dict = field(default_factory=dict)
    mcap_info: dict = field(default_factory=dict)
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
                   say=say, plant_values=plant_values)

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
        """The graph's environment for this process's rclpy too; SIGINT and SIGTERM act as
        Ctrl-C, even where the shell that started fly left SIGINT ignored (a command put in
        the background by a script), as the nodes take them."""
        self.env = graph_env(self.domain)
        os.environ.update({k: self.env[k] for k in (
            "ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION",
            DDS_PROFILE_VAR) if k in self.env})
        import rclpy  # noqa: F401 (imported once the environment is set)
        from quad_core.node_tools import make_executor  # noqa: F401
        from quad_bringup.recording import Recording  # noqa: F401
        from quad_bringup.metrics import summarize  # noqa: F401
        from rclpy.signals import SignalHandlerOptions  # noqa: F401
        signal.signal(signal.SIGINT, signal.default_int_handler)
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
            sup = Supervisor(self, Patience.of(self.plant_values, lease_s(self.env)))
            sup.spawn_nodes()
            sup.run()
        except KeyboardInterrupt:
            self.status, self.message = ABORTED, "Ctrl-C"
            self.say("fly: Ctrl-C, stopping the graph")
        except OSError as e:
            if disk_problem(e) is None:
                self.bug, self.status, self.message = e, ABORTED, f"launcher error: {e!r}"
            else:                # e.g. the node logs' folder could not be made
                self.run.fail(e)
                self.status, self.message = self.run.outcome(self.recording)
        except Exception as e:   # noqa: BLE001 (a bug: the graph is stopped, then it is raised)
            self.bug, self.status, self.message = e, ABORTED, f"launcher error: {e!r}"
        self.t_end = time.monotonic()

    def take(self, before_ns=None) -> None:
        """The table's rows before ``before_ns`` (all if None) into flight.csv. A Ctrl-C
        (or SIGTERM) that comes meanwhile is held until they are written: taken from the
        table and cut from the file, they would be lost."""
        with _interrupts_held():
            rows = self.recording.table.take_rows(before_ns)
            if len(rows) and self.run.csv.append(rows):
                self.chunks.append(rows)

    def _start_recording(self) -> None:
        from quad_bringup.recording import Recording
        from quad_core.contract import frame_grids, publishers
        a = self.a
        self.recording = Recording(
            self.node, self.run.path / "flight.mcap" if a.record else None, a.namespace,
            self.period_ns, self.lockstep, publishers(a.position, a.attitude, a.estimator),
            frame_grids(self.plant_values))
        self.ex.add_node(self.node)
        from quad_core.node_tools import SpinThread
        self.spin = SpinThread(self.ex, self.ctx)

    def drain_and_stop(self) -> None:
        """Let the recorder drain (unless the disk failed or a bug ended the flight), then
        stop the nodes and rclpy whatever happens."""
        import rclpy
        try:
            rec = self.recording
            if rec is not None and self.run.error(rec) is None and self.bug is None:
                held_at = None
                if self.status in (ABORTED, TIMEOUT) \
                        and rec.table.status.get("outcome") not in ENDED:
                    # Stopped by fly (Ctrl-C, its timeout) with the plant still flying: the
                    # steps the plant runs ahead are recorded whole before the nodes stop.
                    held_at = rec.hold_plant(int(self.plant_values["record_window"])
                                             * self.period_ns)
                self._drain(held_at)
        except KeyboardInterrupt:
            pass
        finally:
            self.rss_end = rss(self.procs)
            self.cpu_end = cpu(self.procs)
            self.codes = stop_all(self.procs)
            # The spin thread ends, then the context; no exception may leave it running
            # (the interpreter's exit would destroy the executor under it: "terminate
            # called").
            if self.spin is not None:
                self.spin.stop()
            else:
                rclpy.shutdown(context=self.ctx)
            self.ex.shutdown(timeout_sec=1.0)

    def _drain(self, held_at: int | None = None) -> None:
        """Let the recorder drain its queues up to the plant's final state before the nodes
        stop (in lockstep, with time for the replays of what it lacks). ``held_at``: the
        last step a plant held by its record window can reach (Recording.hold_plant),
        drained to unless the plant ends first."""
        rec = self.recording
        deadline = time.monotonic() + (15.0 if self.lockstep else 5.0)
        while time.monotonic() < deadline and self.run.error(rec) is None:
            status = rec.table.status
            end_ns = held_at if held_at is not None and status.get("outcome") not in ENDED \
                else int(round(float(status.get("sim_time", "0")) * 1e9))
            if rec.complete(end_ns):
                return
            time.sleep(0.02)

    def close_record(self) -> None:
        """Close flight.mcap and flight.csv (the last rows in), give the domain id back; a
        disk error found now overrides the plant's outcome or the timeout."""
        run, rec = self.run, self.recording
        if rec is not None:
            self.mcap_info, self.stamp_counts = rec.close()
        self._release_domain()
        if rec is not None and run.error(rec) is None:
            self.take()
        run.csv.close()
        run.check_still_there()
        if run.error(rec) is not None and (self.status in ENDED or self.status == TIMEOUT):
            self.status, self.message = run.outcome(rec)

    def write_summary(self) -> None:
        write_summary(self)

    def draw_plots(self) -> None:
        draw_plots(self)

    def report(self) -> int:
        return report(self)


def preflight(a):
    """Everything about the command line that can be wrong, before anything starts:
    returns (overrides, the plant's values, node specs); LookupError / ValueError with
    the reason otherwise."""
    from quad_bringup.preflight import check_domain_id, check_namespace, merged_values
    nodes = graph_nodes(a.position, a.attitude, a.estimator)
    overrides = parse_overrides(a.set, nodes)
    if a.estimator:
        overrides.setdefault("plant", {})["sensors"] = "true"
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
    if a.estimator:
        from quad_bringup.preflight import estimator_shares
        mine = overrides.setdefault(ESTIMATOR, {})
        mine.update(estimator_shares(plant))
        values[ESTIMATOR] = merged_values(ESTIMATOR, a.config, gains[ESTIMATOR], mine)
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




def entry() -> None:
    """fly's process entry (its console script and ``python -m``): once the run folder is
    written, the process ends on fly's verdict (:func:`quad_core.process.exit_process`)."""
    from quad_core.process import exit_process
    exit_process(main())


if __name__ == "__main__":
    entry()

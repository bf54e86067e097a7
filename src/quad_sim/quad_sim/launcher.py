"""``fly``: start the whole node graph, fly one episode, write a run folder.

    fly [--config tuned|paper|FILE-PREFIX] [--duration S] [--gains PARAMS.yaml] ...

Starts plant, reference, backstepping and MPC controllers as separate processes (what
``ros2 run`` would start) with ``share/<pkg>/config/<config>.yaml``, in a ROS domain of
its own with localhost-only discovery, records what crosses the graph, stops every process
with SIGINT at the end (or on Ctrl-C) and checks their exit codes. The run folder holds
flight.csv (quad_sim.metrics.COLUMNS), summary.json, the node logs, the figures and, with
--record (the default), flight.mcap: every topic of the graph (quad_sim.bag).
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

from quad_sim.graph import (DDS_PROFILE_VAR, NODES, Process, graph_env, node_args,
                            cpu_s, pick_domain_id, release_domain_id, rss_mb, stop_all)

FINAL = ("finished", "diverged", "flew_away", "tumbled", "command_timeout", "aborted")


def node_specs(config: str, gains: str | None, overrides: dict, namespace: str) -> list:
    """(package, executable, ros_args) for each node of the graph."""
    return [(pkg, exe, node_args(pkg, config, overrides.get(pkg), namespace,
                                 [gains] if gains and pkg == "quad_backstepping" else ()))
            for pkg, exe in NODES]


def parse_overrides(items) -> dict:
    """["quad_sim.duration=30", ...] -> {"quad_sim": {"duration": "30"}}."""
    out: dict = {}
    for it in items or []:
        key, sep, val = it.partition("=")
        pkg, dot, name = key.partition(".")
        if not sep or not dot:
            raise SystemExit(f"fly: --set wants PACKAGE.PARAM=VALUE, got {it!r}")
        out.setdefault(pkg, {})[name] = val
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="fly", description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="tuned",
                    help="config name in share/<pkg>/config (tuned, paper) [tuned]")
    ap.add_argument("--duration", type=float, help="s of simulated flight (default: config)")
    ap.add_argument("--gains", help="backstepping params YAML (e.g. from ./quad tune)")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), help="plant mode")
    ap.add_argument("--set", action="append", metavar="PKG.PARAM=VALUE",
                    help="override one parameter, e.g. quad_backstepping.k1=20.0")
    ap.add_argument("--namespace", default="", help="namespace of the whole graph")
    ap.add_argument("--runs-dir", default=os.environ.get("QUAD_RUNS_DIR", "runs"))
    ap.add_argument("--name", help="run folder name (default: time stamp + config)")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: a free one)")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--record", action=argparse.BooleanOptionalAction, default=True,
                    help="record every topic of the graph into flight.mcap [on]")
    ap.add_argument("--timeout", type=float, default=3600.0,
                    help="s (wall) after which the flight is abandoned")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)

    overrides = parse_overrides(a.set)
    if a.duration is not None:
        overrides.setdefault("quad_sim", {})["duration"] = repr(float(a.duration))
    # The plant waits until the recorder is connected, so the run folder has the whole flight.
    overrides.setdefault("quad_sim", {}).setdefault("autostart", "false")
    if a.mode:
        overrides.setdefault("quad_sim", {})["mode"] = a.mode
    cfg_label = Path(a.config).stem
    name = a.name or dt.datetime.now().strftime("%Y%m%d-%H%M%S-") + cfg_label
    run_dir = Path(a.runs_dir) / name
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        specs = node_specs(a.config, a.gains, overrides, a.namespace)
    except LookupError as e:
        print(f"fly: {e}", file=sys.stderr)
        return 2

    domain = a.domain_id if a.domain_id is not None else pick_domain_id()
    env = graph_env(domain)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                           "RMW_IMPLEMENTATION", DDS_PROFILE_VAR)
                       if k in env})
    import rclpy
    from quad_sim.node_tools import make_executor
    from quad_sim.recorder import FlightRecorder, GraphRecorder, write_csv
    from quad_sim.metrics import summarize

    say = (lambda *x: None) if a.quiet else (lambda *x: print(*x, file=sys.stderr, flush=True))
    from rclpy.signals import SignalHandlerOptions

    def _terminate(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, _terminate)
    ctx = rclpy.Context()
    # The launcher handles Ctrl-C itself (stop the graph, write the run folder).
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("flight_recorder", context=ctx, namespace=a.namespace or None)
    # Recording: the MCAP recorder's subscriptions feed the flight table too (one delivery
    # per message to this process, not two).
    rec = FlightRecorder(node, subscribe=not a.record)
    graph_rec = (GraphRecorder(node, run_dir / "flight.mcap", a.namespace, taps=rec.tap)
                 if a.record else None)
    ex = make_executor(ctx)
    ex.add_node(node)
    from quad_sim.node_tools import spin as spin_until_shutdown
    spin = threading.Thread(target=spin_until_shutdown, args=(ex, ctx), daemon=True)
    spin.start()

    say(f"fly: config {a.config}, ROS_DOMAIN_ID={domain}, run folder {run_dir}")
    procs = [Process(pkg, exe, args, env, run_dir / "logs") for pkg, exe, args in specs]
    t_start = time.monotonic()
    t_first = None
    from std_srvs.srv import Trigger
    reset = node.create_client(Trigger, "plant/reset")
    started = False
    status = "aborted"
    message = ""
    last_print = 0.0
    died = None
    rss_start = None
    cpu_first = {}
    chunks, taken_ns = [], 0
    graph_up = None          # when the graph was connected (the recording may lag behind)
    warned = False
    try:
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
            settled = min(rec.last_stamp - TAKE_EVERY_NS, rec.settled_ns())
            if settled - taken_ns > TAKE_EVERY_NS:
                # Hand the rows over as the flight goes (the last second stays behind, and
                # so does every stamp a topic has not passed yet: a recorder lagging on one
                # topic would otherwise hand over rows with its column missing).
                taken_ns = settled
                chunks.append(rec.take_rows(taken_ns))
            if st.get("outcome") in FINAL:
                status, message = st["outcome"], st.get("message", "")
                break
            dead = [p for p in procs if not p.alive()]
            if dead:
                died = dead[0]
                status, message = "node_died", f"{died.name} exited with {died.proc.returncode}"
                break
            if now - t_start > a.timeout:
                status, message = "timeout", f"no end within {a.timeout} s"
                break
            if now - last_print > 5.0 and t_first is not None:
                last_print = now
                sim = _sim_time(st)
                say(f"  t = {sim:7.2f} s simulated, {now - t_first:6.1f} s wall, "
                    f"real-time factor {sim / max(1e-9, now - t_first):5.1f}")
    except KeyboardInterrupt:
        status, message = "aborted", "Ctrl-C"
        say("fly: Ctrl-C, stopping the graph")
    t_end = time.monotonic()
    # Let the recorder drain its queues up to the final state before stopping the nodes.
    final_ns = int(round(float(rec.status.get("sim_time", "0")) * 1e9))
    deadline = time.monotonic() + 5.0
    while not (rec.complete(final_ns) and (graph_rec is None or graph_rec.complete(final_ns))) \
            and time.monotonic() < deadline:
        time.sleep(0.02)
    rss_end = _rss(procs)
    cpu_end = _cpu(procs)
    codes = stop_all(procs)
    rclpy.shutdown(context=ctx)      # ends the spin thread's loop
    spin.join(timeout=5.0)
    recording = graph_rec.close() if graph_rec is not None else {}
    if a.domain_id is None:
        release_domain_id(domain)

    chunks.append(rec.take_rows())
    table = np.concatenate(chunks)
    write_csv(run_dir / "flight.csv", table)
    wall = (t_end - t_first) if t_first else math.nan
    summary = summarize(table)
    summary.update({
        "config": a.config, "exit_status": status, "message": message,
        "wall_time_s": wall,
        "real_time_factor": summary.get("sim_time_s", 0.0) / wall if wall else math.nan,
        "control_period_s": float(table[1, 0] - table[0, 0]) if len(table) > 1 else math.nan,
        "saturated_steps": int(rec.status.get("saturated_steps", 0)),
        "plant_refused_inputs": int(rec.status.get("refused_inputs", 0)),
        "node_exit_codes": codes, "ros_domain_id": domain, "gains_file": a.gains,
        "overrides": overrides, **recording,
        # MiB per process after RSS_WARMUP_S of simulated flight and at the end
        "rss_mb": {k: {"start": (rss_start or {}).get(k, math.nan), "end": v}
                   for k, v in rss_end.items()},
        # CPU s per process from the first step to the end (2 cores: the graph is CPU-bound
        # when their sum per step nears twice the wall time per step)
        "cpu_s": {k: v - cpu_first.get(k, math.nan) for k, v in cpu_end.items()}})
    steps = len(table) - 1
    if steps > 0:
        summary["cpu_ms_per_step"] = sum(summary["cpu_s"].values()) * 1e3 / steps
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    if not a.no_plots and len(table) > 1:
        from quad_sim.plots import plot_flight
        plot_flight(table, run_dir, f"({a.config})")
    if died is not None:
        say(f"fly: {died.name} died; last lines of its log:\n{died.log_tail()}")
    bad_exit = {k: v for k, v in codes.items() if v not in (0,)}
    say(f"fly: {status} {message}")
    if "max_abs_err_x" in summary:
        say("fly: max |error| after 5 s: x {max_abs_err_x:.4f} m, y {max_abs_err_y:.4f} m, "
            "z {max_abs_err_z:.4f} m; max tilt {max_tilt_deg:.1f} deg; "
            "real-time factor {real_time_factor:.1f}".format(**summary))
    if bad_exit:
        say(f"fly: nodes that did not exit cleanly: {bad_exit}")
    print(run_dir)
    return 0 if status == "finished" and not bad_exit else 1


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

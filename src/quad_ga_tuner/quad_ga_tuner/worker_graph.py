"""``worker_graph``: keep one graph (plant, reference, a position loop, an attitude loop)
running for coordinators to attach to (``./quad compare --attach N``,
``./quad tune --attach N``), here or on another machine.

    ros2 run quad_ga_tuner worker_graph --domain-id 42 --position se3 --attitude se3

``--estimator ekf``: the plant's sensors on and the estimator node in the graph
(docs/estimator.md), as the graphs tune and compare spawn for episodes on the estimator;
a coordinator sends such a graph its episodes on that estimator only (and the others to
graphs without one). The plant waits for episodes and draws nothing for RViz
(quad_ga_tuner.episodes.EPISODE_PLANT); a coordinator drives it through the nodes'
services. Discovery: the environment's ROS_AUTOMATIC_DISCOVERY_RANGE /
ROS_STATIC_PEERS when set (across machines: ROS_STATIC_PEERS=<the coordinator's address>
on either side), else localhost only. Ctrl-C (or SIGTERM) stops the nodes with SIGINT;
if a node dies the graph stops and the exit code is 1 (the coordinator re-runs the
episode it was flying elsewhere).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

from quad_core.dds import DDS_PROFILE_VAR

BUSY_PROBE_S = 3.0      # s of discovery before the domain counts as free


def parse_args(argv):
    from quad_bringup.launcher import OneLineParser
    from quad_core.contract import ATTITUDE_LOOP, DEFAULT_LOOPS, POSITION_LOOP, loop_names
    ap = OneLineParser(prog="worker_graph", description=__doc__.splitlines()[0])
    ap.add_argument("--domain-id", type=int, required=True, help="ROS_DOMAIN_ID to serve in")
    ap.add_argument("--position", default=DEFAULT_LOOPS[POSITION_LOOP],
                    choices=loop_names(POSITION_LOOP))
    ap.add_argument("--attitude", default=DEFAULT_LOOPS[ATTITUDE_LOOP],
                    choices=loop_names(ATTITUDE_LOOP))
    ap.add_argument("--estimator", default="",
                    help="fly on estimated state: the plant's IMU and motion capture, fused "
                         "by the quad_estimator node (docs/estimator.md) [off: true state]")
    ap.add_argument("--config", default="tuned")
    ap.add_argument("--log-dir", help="node logs (default: none)")
    ap.add_argument("--compose", action=argparse.BooleanOptionalAction, default=True,
                    help="the nodes in one container process (--no-compose: one process "
                         "per node) [on]")
    return ap.parse_args(argv)


def graph_of(position: str, attitude: str, estimator: str, config: str) -> tuple:
    """(nodes, node -> {parameter: -p text}) of a worker graph: the plant waits for
    episodes; with ``estimator`` its sensors are on and the estimator node has the values
    it shares with the plant (quad_bringup.preflight.estimator_overrides). Every node's
    values are checked (PreflightError, LookupError)."""
    from quad_bringup.graph import graph_nodes
    from quad_bringup.preflight import estimator_overrides, merged_values
    from quad_core.contract import ESTIMATOR, PLANT
    from quad_ga_tuner.episodes import EPISODE_PLANT
    nodes = graph_nodes(position, attitude, estimator)
    plant = dict(EPISODE_PLANT)
    params = {PLANT: plant}
    if estimator:
        params[ESTIMATOR] = estimator_overrides(config, plant)
    for _, _, node in nodes:
        merged_values(node, config, (), params.get(node))
    return nodes, params


def settings_problem(a) -> str | None:
    """Why the options (environment, estimator, domain, log folder, the nodes' parameters
    of the config) cannot work; None when they can (``a.estimator`` then the one
    options.estimator accepted)."""
    from quad_bringup.preflight import PreflightError
    from quad_ga_tuner import options as opt
    try:
        opt.environment()
        a.estimator = opt.estimator(a.estimator, "--estimator")
        opt.domain_id(a.domain_id, "--domain-id")
        if a.log_dir is not None:
            opt.output_dir(a.log_dir, "--log-dir")
        graph_of(a.position, a.attitude, a.estimator, a.config)
    except (opt.OptionError, PreflightError, LookupError) as e:
        return str(e)
    return None


def graph_in_domain(domain_id: int, env: dict):
    """The (plant, controller) pair of a graph already in the domain, None when there is
    none, discovered as the graph's nodes will be (``env``'s discovery settings)."""
    # A second graph in the domain would put a second publisher on every topic of the
    # first (whose nodes would refuse both): refuse to start one.
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                           "ROS_STATIC_PEERS", DDS_PROFILE_VAR) if k in env})
    from quad_ga_tuner.episodes import graph_pair
    try:
        return graph_pair(domain_id, timeout=BUSY_PROBE_S)
    except LookupError:
        return None


def serve(procs, stop: threading.Event) -> int:
    """Keep the graph's processes until ``stop`` is set or one of them dies, then stop
    them all; the exit code (1: a node died or did not exit cleanly)."""
    from quad_bringup.graph import stop_all
    died = None
    while not stop.wait(0.2):
        dead = [p for p in procs if not p.alive()]
        if dead:
            died = dead[0]
            break
    codes = stop_all(procs)
    if died is not None:
        print(f"worker_graph: {died.exit_message()}; stopped",
              file=sys.stderr)
        return 1
    bad = {k: v for k, v in codes.items() if v != 0}
    if bad:
        print(f"worker_graph: nodes that did not exit cleanly: {bad}", file=sys.stderr)
    return 0 if not bad else 1


def main(argv=None) -> int:
    from quad_bringup.graph import graph_env, start_graph
    a = parse_args(sys.argv[1:] if argv is None else argv)
    problem = settings_problem(a)
    if problem is not None:
        print(f"worker_graph: {problem}", file=sys.stderr)
        return 2
    nodes, params = graph_of(a.position, a.attitude, a.estimator, a.config)
    env = graph_env(a.domain_id, discovery=None)
    busy = graph_in_domain(a.domain_id, env)
    if busy is not None:
        print(f"worker_graph: ROS_DOMAIN_ID {a.domain_id} already has a graph "
              f"({busy[0]}+{busy[1]}); pick another --domain-id", file=sys.stderr)
        return 2
    from pathlib import Path
    logs = Path(a.log_dir) if a.log_dir else None
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    procs = start_graph(nodes, a.config, env, logs, params, a.compose)
    on = f" on the estimator {a.estimator}" if a.estimator else ""
    print(f"worker_graph: {a.position}+{a.attitude}{on} in ROS_DOMAIN_ID {a.domain_id} "
          f"(pid {os.getpid()})", flush=True)
    return serve(procs, stop)


if __name__ == "__main__":
    raise SystemExit(main())

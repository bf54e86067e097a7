"""``compare``: fly a matrix of controller pairs x trajectories x conditions x seeds over
DDS worker graphs and write a comparison table (quad_ga_tuner.campaign).

    ./quad compare --pairs backstepping+mpc,se3+se3,pid+pid --trajectories helix,figure8 \\
        --conditions nominal,disturbed --seeds 10 --tune-episodes 60

The episodes are tasks of the engine (quad_ga_tuner.engine, Dask distributed;
docs/cluster.md): a local cluster of ``--workers`` processes, or the workers of
``--scheduler tcp://HOST:PORT``, each flying on a graph of its own (a ROS domain of its own,
localhost discovery), plus graphs already running (``--attach`` DOMAIN[,DOMAIN...]: started
with ``ros2 run quad_ga_tuner worker_graph``, here or on another machine; the pair a graph
flies is read from its node names). An episode sets the plant's seed, condition and
initial state and the reference's trajectory through the nodes' parameter services, then
flies as the tuner's episodes do. An episode whose graph broke is flown again by the engine
(``--retries``), and so is the episode of a worker lost mid-campaign. With
``--tune-episodes N`` every pair's gains (both loops) are first tuned by the GA with the same
budget and fitness (joint mode, helix, nominal), on the same engine.

Run folder: comparison.md and comparison.json (the table; same options, same bytes),
episodes.json (every episode's metrics), gains.json, figures (errors.png, paths.png),
timing.json (wall times, episodes per engine worker, lost attached graphs) and the tuning
runs.
"""
from __future__ import annotations

import argparse
import datetime as dt
import math
from pathlib import Path
import sys
import threading
import time

from quad_bringup.runfolder import check_name, disk_problem, write_text
from quad_ga_tuner import campaign as C
from quad_ga_tuner import options as opt


def options(argv=None):
    from quad_bringup.launcher import OneLineParser
    ap = OneLineParser(prog="compare", description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", default="backstepping+mpc,se3+se3,pid+pid",
                    help="POSITION+ATTITUDE loops, comma-separated [%(default)s]")
    ap.add_argument("--trajectories", default="helix,figure8",
                    help=f"of {', '.join(C.TRAJECTORIES)} [%(default)s]")
    ap.add_argument("--conditions", default="nominal,disturbed",
                    help=f"of {', '.join(C.CONDITIONS)} [%(default)s]")
    ap.add_argument("--seeds", type=int, default=10, help="seeds per cell [%(default)s]")
    ap.add_argument("--first-seed", type=int, default=1, help="[%(default)s]")
    ap.add_argument("--duration", type=float, default=20.0,
                    help=f"s per episode, longer than the error window (from t = "
                         f"{C.TRANSIENT:g} s; for step from {C.error_window('step'):g} s) "
                         f"[%(default)s]")
    ap.add_argument("--workers", type=int, default=2,
                    help=f"graphs spawned here, 0..{opt.MAX_WORKERS} [%(default)s]")
    ap.add_argument("--attach", default="", help="ROS_DOMAIN_IDs of running worker graphs")
    ap.add_argument("--scheduler", default="",
                    help="tcp://HOST:PORT of a Dask scheduler whose workers fly the episodes "
                         "(docs/cluster.md); default: a local cluster of --workers")
    ap.add_argument("--tune-episodes", type=int, default=0,
                    help="GA budget per pair before the campaign; 0: the configs' gains")
    ap.add_argument("--tune-duration", type=float, default=10.0,
                    help="s of helix per tuning episode [%(default)s]")
    ap.add_argument("--tune-seed", type=int, default=1, help="[%(default)s]")
    ap.add_argument("--config", default="tuned", help="config of the graphs [%(default)s]")
    ap.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                    help="a loop's parameter in every episode of the pairs with that node "
                         "(e.g. backstepping.disturbance_observer=true), checked as fly "
                         "checks it; the table's meta lists them")
    ap.add_argument("--compose", action=argparse.BooleanOptionalAction, default=True,
                    help="each spawned graph in one container process (--no-compose: one "
                         "process per node) [on]")
    ap.add_argument("--episode-timeout", type=float, default=120.0,
                    help="s (wall) before an episode counts as hung [%(default)s]")
    ap.add_argument("--retries", type=int, default=2,
                    help="times an episode that could not be flown is flown again")
    ap.add_argument("--output-dir", default="runs", help="[%(default)s]")
    ap.add_argument("--name", help="run folder name (default: compare-<time stamp>)")
    ap.add_argument("--no-plots", action="store_true")
    a = ap.parse_args(argv)
    try:
        a.pair_list = C.parse_pairs(a.pairs)
        a.trajectory_list = C.parse_names(a.trajectories, C.TRAJECTORIES, "trajectory")
        a.condition_list = C.parse_names(a.conditions, C.CONDITIONS, "condition")
        if a.seeds < 1 or a.first_seed < 0:
            raise ValueError("need --seeds >= 1 and --first-seed >= 0")
        opt.campaign_duration(a.duration, a.trajectory_list, "--duration")
        opt.episode_duration(a.tune_duration, "--tune-duration")
        opt.episode_timeout(a.episode_timeout, "--episode-timeout")
        if a.tune_episodes < 0 or a.retries < 0:
            raise ValueError("--tune-episodes and --retries must be >= 0")
        a.overrides = loop_overrides(a.set, a.pair_list, a.config)
        if a.set and a.tune_episodes:
            raise ValueError("--set applies to the campaign's episodes, not to the GA's: "
                             "tune with ./quad tune, then give the gains to the loops")
        a.attach_list = opt.attach_list(a.attach, "--attach")
        opt.scheduler(a.scheduler, a.attach_list, "--scheduler")
        if a.workers == 0 and not a.attach_list and not a.scheduler:
            raise ValueError("need --workers >= 1 or --attach")
        opt.workers(a.workers, a.attach_list or a.scheduler, "--workers")
        if a.name is not None:
            check_name(a.name)
        opt.output_dir(a.output_dir, "--output-dir")
    except ValueError as e:
        ap.error(str(e))
    return a


def loop_overrides(items, pairs, config: str) -> dict:
    """pair -> {node: {parameter: value}} of ``--set NODE.PARAM=VALUE`` items: each names a
    loop node of one of the pairs (the conditions and trajectories own the plant's and the
    reference's parameters), and its value is checked and typed against the node's declared
    parameters and the config, as ``fly --set`` is (PreflightError, a ValueError, says why)."""
    from quad_bringup.launcher import parse_overrides
    from quad_bringup.preflight import merged_values
    from quad_core.contract import ATTITUDE_LOOP, POSITION_LOOP, loop
    nodes = {pair: [loop(POSITION_LOOP, pair[0]), loop(ATTITUDE_LOOP, pair[1])]
             for pair in pairs}
    specs = {lp.node: (lp.package, lp.executable, lp.node)
             for lps in nodes.values() for lp in lps}
    by_node = parse_overrides(items, tuple(specs.values()))
    typed = {n: {k: merged_values(n, config, overrides=v)[k] for k in v}
             for n, v in by_node.items()}
    return {f"{p}+{t}": {lp.node: typed[lp.node] for lp in nodes[(p, t)] if lp.node in typed}
            for p, t in pairs}


def tune_pairs(a, out: Path, say, stop, engine, remote: list) -> dict:
    """pair -> {node: {parameter: value}}: the GA's best gains of both loops of each pair
    (the same budget, fitness, seed and episode for all)."""
    from quad_ga_tuner.tuner_node import DEFAULTS, tune
    gains = {}
    for pos, att in a.pair_list:
        attach = ",".join(str(d) for d, kind in remote if kind == (pos, att, ""))
        o = dict(DEFAULTS, position=pos, attitude=att, tune="both", mode="joint",
                 episodes=a.tune_episodes, workers=a.workers, attach=attach,
                 scheduler=a.scheduler, seed=a.tune_seed,
                 episode_duration=a.tune_duration, episode_timeout=a.episode_timeout,
                 config=a.config, compose=a.compose,
                 output_dir=str(out / "tune" / f"{pos}+{att}"))
        say(f"compare: tuning {pos}+{att} ({a.tune_episodes} episodes)")
        code, best = tune(o, lambda status: None, stop, engine)
        if code != 0:
            raise RuntimeError(f"tuning {pos}+{att} ended with exit code {code}")
        gains[f"{pos}+{att}"] = best
    return gains


def attached_pairs(a) -> list:
    """[(domain, (position, attitude, estimator))] of the ``--attach`` graphs
    (episodes.graph_kind); LookupError naming a domain where none shows up within
    options.ATTACH_PROBE_S s; OptionError when the conditions' estimator has no graph
    (options.estimator_graphs)."""
    from quad_ga_tuner.episodes import graph_kind
    remote = [(d, graph_kind(d, timeout=opt.ATTACH_PROBE_S)) for d in a.attach_list]
    for est in dict.fromkeys(C.estimator(c) for c in a.condition_list):
        opt.estimator_graphs(est, a.workers, a.scheduler, [k[2] for _, k in remote],
                             "--workers")
    return remote


def logs_of(ep) -> str:
    """The node logs' folder of an episode's graph: per pair, and per estimator (a graph
    of its own)."""
    est = C.estimator(ep.condition)
    return f"{ep.pair}_{est}" if est else ep.pair


def fly_matrix(a, episodes: list, gains: dict, log_dir: Path | None, say, stop, remote: list,
               engine) -> tuple:
    """Fly ``episodes`` on the engine (quad_ga_tuner.engine): its workers' own graphs and
    the ``remote`` ones ((domain, (position, attitude, estimator)) of
    :func:`attached_pairs`); (results: key ->
    metrics, kept tables, timing). The results are put together in the matrix's order."""
    from quad_bringup.graph import cpu_s
    from quad_ga_tuner.engine import Job, Progress, breakdown
    attached = dict(remote)
    # A graph flies one pair with or without the estimator (episode_task): the episodes
    # go out grouped so, for fewer graph restarts; the results are keyed by episode.
    order = {p: i for i, p in enumerate(dict.fromkeys(ep.pair for ep in episodes))}
    episodes = sorted(episodes, key=lambda ep: (order[ep.pair], C.estimator(ep.condition)))
    jobs = []
    for ep in episodes:
        params = C.episode_params(ep, a.duration)
        params.update(gains.get(ep.pair, {}))
        for node, values in a.overrides.get(ep.pair, {}).items():
            params[node] = {**params.get(node, {}), **values}
        keep = ep.condition == a.condition_list[0] and ep.seed == a.first_seed
        jobs.append(Job(ep.position, ep.attitude, a.config, a.duration, a.episode_timeout,
                        params, window=C.error_window(ep.trajectory), keep_table=keep,
                        log_dir=str(log_dir / logs_of(ep)) if log_dir else None,
                        attach=engine.attach, tag=ep.key(), compose=a.compose,
                        estimator=C.estimator(ep.condition)))
    progress = Progress(len(jobs))
    n_workers = engine.n_workers()
    say(f"compare: {len(jobs)} episodes on {n_workers} engine worker(s)")

    def done(i, m):
        err = m.get("max_error")
        err = f"{1e3 * err:8.2f} mm" if isinstance(err, float) and math.isfinite(err) \
            else "       — mm"
        say(f"  {progress.add()}  {jobs[i].tag:40s} {m['outcome']:10s} max error {err}  "
            f"({m.get('worker', m.get('reason', ''))})")
    t0, cpu0 = time.monotonic(), cpu_s()
    out = engine.map(jobs, done, lambda j: engine.where((j.position, j.attitude), attached,
                                                        j.estimator), stop)
    wall, cpu = time.monotonic() - t0, cpu_s() - cpu0
    results, tables, per_worker, timings = {}, {}, {}, []
    for ep, job, m in zip(episodes, jobs, out):
        if m is None:
            continue                            # interrupted before it was flown
        m = dict(m)
        where = m.pop("worker", None)
        m.pop("wall_s", None)
        if "timing" in m:
            timings.append(m.pop("timing"))
        table = m.pop("table", None)
        if table is not None:
            tables[(ep.pair, ep.trajectory)] = table        # for paths.png
        if where is not None:
            per_worker[where] = per_worker.get(where, 0) + 1
        results[ep.key()] = m
    return results, tables, {"episodes_per_worker": per_worker,
                             "lost_attached_graphs": engine.lost_attached(),
                             "breakdown": breakdown(timings, wall, n_workers, cpu)}


def on_engine(a, out: Path, say, stop, remote: list) -> tuple:
    """Tune (``--tune-episodes``) and fly the matrix on one engine: (gains, monotonic time
    the tuning ended, episodes, results, kept tables, timing)."""
    from quad_ga_tuner.engine import Engine
    engine = Engine(a.workers, a.scheduler or None, a.attach_list, a.retries, say)
    try:
        gains = tune_pairs(a, out, say, stop, engine, remote) if a.tune_episodes else {}
        t_tuned = time.monotonic()
        episodes = C.matrix(a.pair_list, a.trajectory_list, a.condition_list, a.seeds,
                            a.first_seed)
        logs = out / "logs" if engine.local else None
        return (gains, t_tuned, episodes,
                *fly_matrix(a, episodes, gains, logs, say, stop, remote, engine))
    finally:
        engine.close()


def run(a, say, stop) -> int:
    from quad_bringup.runfolder import make_run_dir
    try:
        remote = attached_pairs(a)
    except (LookupError, opt.OptionError) as e:
        say(f"compare: {e}")
        return 2
    for d, (p, t, est) in remote:
        say(f"compare: domain {d} flies {p}+{t}" + (f" on the estimator {est}" if est else ""))
    try:
        out = make_run_dir(a.output_dir, a.name, "compare")
    except FileExistsError:
        say(f"compare: run folder {Path(a.output_dir) / a.name} exists already; pick "
            f"another --name")
        return 2
    except OSError as e:
        say(f"compare: cannot write the run folder under {a.output_dir}: "
            f"{disk_problem(e) or e}")
        return 2
    say(f"compare: run folder {out}")
    t0 = time.monotonic()
    gains, t_tuned, episodes, results, tables, timing = on_engine(a, out, say, stop, remote)
    wall = time.monotonic() - t0
    rows = C.aggregate(results)
    meta = {"pairs": [f"{p}+{t}" for p, t in a.pair_list], "trajectories": a.trajectory_list,
            "conditions": a.condition_list, "seeds": a.seeds, "first_seed": a.first_seed,
            "duration": a.duration, "config": a.config, "tune_episodes": a.tune_episodes,
            "tune_duration": a.tune_duration, "tune_seed": a.tune_seed,
            "gains": gains, **({"set": sorted(a.set)} if a.set else {})}
    write_text(out / "comparison.json", C.dumps({"meta": meta, "rows": rows}))
    write_text(out / "episodes.json", C.dumps(results))
    write_text(out / "gains.json", C.dumps(meta["gains"]))
    write_text(out / "comparison.md", C.markdown(rows, {**meta, "gains": {}}))
    flown = sum(r["outcome"] != "not_flown" for r in results.values())
    write_text(out / "timing.json", C.dumps({
        "wall_time_s": wall, "tuning_s": t_tuned - t0, "campaign_s": wall - (t_tuned - t0),
        "episodes": len(episodes), "flown": flown,
        "episodes_per_minute": flown / max(1e-9, (wall - (t_tuned - t0)) / 60.0),
        **timing, "finished": dt.datetime.now().isoformat(timespec="seconds")}))
    if not a.no_plots and rows:
        from quad_ga_tuner.compare_plots import plot_errors, plot_paths
        plot_errors(out / "errors.png", results, meta)
        plot_paths(out / "paths.png", tables, meta)
    say((out / "comparison.md").read_text())
    missing = len(episodes) - flown
    if missing:
        say(f"compare: {missing} of {len(episodes)} episodes NOT FLOWN (episodes.json says "
            f"why); the table covers the rest")
    unmeasured = sum(r["outcome"] == C.NO_METRICS for r in results.values())
    if unmeasured:
        say(f"compare: {unmeasured} flown episodes gave no finite metrics "
            f"({C.NO_METRICS}; episodes.json says why)")
    if stop():
        say("compare: interrupted")
        return 130
    print(out, flush=True)
    return 0 if not (missing or unmeasured) else 1


def main(argv=None) -> int:
    a = options(sys.argv[1:] if argv is None else argv)
    try:
        opt.environment()
    except opt.OptionError as e:
        print(f"compare: {e}", file=sys.stderr)
        return 2
    import signal
    stopping = threading.Event()

    def on_signal(signum, frame):
        stopping.set()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    say = lambda *x: print(*x, file=sys.stderr, flush=True)  # noqa: E731
    try:
        return run(a, say, stopping.is_set)
    except (LookupError, RuntimeError) as e:
        print(f"compare: {e}", file=sys.stderr)
        return 1


def entry() -> None:
    """compare's process entry (its console script): the process ends on the campaign's
    verdict once its run folder is written (:func:`quad_core.process.exit_process`), not
    on what the teardown of the engine's local cluster or of rclpy does after it."""
    from quad_core.process import exit_process
    exit_process(main())


if __name__ == "__main__":
    entry()

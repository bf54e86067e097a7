"""``tuner``: tune a loop's gains with the steady-state GA over DDS episodes.

    ros2 run quad_ga_tuner tuner --ros-args -p episodes:=120 -p workers:=2
    ./quad tune --episodes 120 --workers 2          (the same parameters as options)
    ./quad tune --position se3 --attitude se3 --tune both --mode joint

The tuner is a node (``/tuner``): its settings are read-only declared parameters
(``ros2 param list /tuner``, ``ros2 param describe /tuner episodes``), given with
``--ros-args -p`` or a params file, and it publishes its progress, latched, on
``/tuner/progress`` (diagnostic_msgs/DiagnosticStatus: episode, best and median fitness,
episodes per minute, best gains), so ``ros2 topic echo /tuner/progress`` follows a run.

The episodes are tasks of the engine (quad_ga_tuner.engine, Dask distributed;
docs/cluster.md): a local cluster of ``workers`` processes, or the workers of
``scheduler``, each flying on a graph of the four nodes in its own ROS domain; ``attach``
names domains of graphs already running, e.g. on other machines. A generation is ``batch``
candidates, told to the GA in their order: the result does not depend on the workers.
What is tuned: the gains each loop declares (its ``tuning``, quad_ga_tuner.space) of the
``tune`` loop(s) of the pair (``position``, ``attitude``). ``mode``: ``per_axis`` (the
study: one GA per axis over the gains acting on it -- (k1, k2), (k3, k4), (k5, k6) for the
backstepping loop -- each scored by its own axis' fitness, all served by one episode) or
``joint`` (one GA over all, scored by the total). Fitness: quad_ga_tuner.fitness. The
baseline is scored first and joins the population (the result is never worse than it): the
study's Table 1 for the backstepping gains, otherwise the values the config gives. Output: a
new folder ``<output_dir>/<time>-tune`` (quad_bringup.runfolder.make_run_dir) with
gains.yaml (load with ``--params-file`` or ``./quad fly --gains``), history.csv,
convergence.png, summary.json. An ``attach`` domain must show a worker graph of the pair
within options.ATTACH_PROBE_S s, or the tuning is refused (exit 2); an attached graph lost
on the way is dropped and its candidate flown again on another (the engine's retry).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path
import sys
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.node import Node

from quad_core.contract import (ATTITUDE_LOOP, DEFAULT_LOOPS, ESTIMATORS, POSITION_LOOP,
                                loop_names)
from quad_core.declare import declare
from quad_core.params import Param
from quad_core.qos import QOS_LATCHED
from quad_ga_tuner import options as opt
from quad_ga_tuner.ga import GaConfig, SteadyStateGA
from quad_ga_tuner.space import GeneSpace


# The settings: read-only parameters of /tuner (a change mid-run would make no sense).
PARAMS = (
    Param("episodes", 120, "episode budget (the baseline not counted)", 1, 1_000_000,
          read_only=True),
    Param("workers", 2, "parallel graphs spawned here", 0, opt.MAX_WORKERS, read_only=True),
    Param("attach", "", "comma-separated ROS_DOMAIN_IDs of graphs already running",
          read_only=True),
    Param("scheduler", "", "tcp://HOST:PORT of a Dask scheduler whose workers fly the "
          "episodes (docs/cluster.md); empty: a local cluster of `workers`", read_only=True),
    Param("batch", 2, "candidates per GA generation, flown in parallel (the result depends "
          "on it, not on the number of workers)", 1, 10_000, read_only=True),
    Param("population", 12, "GA population per sub-GA", 4, 10_000, read_only=True),
    Param("seed", 1, "seed of the GA (same seed -> same gains)", 0, 2**31 - 1,
          read_only=True),
    Param("mode", "per_axis", "per_axis (the study) or joint", read_only=True),
    Param("position", DEFAULT_LOOPS[POSITION_LOOP],
          "position loop of the graph: " + ", ".join(loop_names(POSITION_LOOP)), read_only=True),
    Param("attitude", DEFAULT_LOOPS[ATTITUDE_LOOP],
          "attitude loop of the graph: " + ", ".join(loop_names(ATTITUDE_LOOP)), read_only=True),
    Param("tune", "position", "whose gains: position, attitude or both", read_only=True),
    Param("episode_duration", 20.0, "s of helix per episode", *opt.EPISODE_DURATION,
          read_only=True),
    Param("episode_timeout", 120.0, "s (wall) before an episode counts as hung",
          *opt.EPISODE_TIMEOUT, read_only=True),
    Param("gain_low", 0.0, "lower bound of every gain (0 and gain_high 0: each gain's "
          "declared tuning range)", 0.0, 1e6, read_only=True),
    Param("gain_high", 0.0, "upper bound of every gain (0: declared ranges)", 0.0, 1e6,
          read_only=True),
    Param("config", "tuned", "config the worker graphs load", read_only=True),
    Param("estimator", "", "state estimator the graphs fly on (an attached one must have "
          "it: worker_graph --estimator), the plant's sensors "
          "on (docs/estimator.md): " + ", ".join(ESTIMATORS) + "; empty: the true state",
          read_only=True),
    Param("compose", True, "each spawned worker graph in one process and executor (quad_bringup "
          "container); false: one process per node", read_only=True),
    Param("output_dir", "runs", "where the <time>-tune folder goes", read_only=True),
)
DEFAULTS = {p.name: p.default for p in PARAMS}


def options(argv) -> list:
    """``--name value`` options (the parameters' names, ``-`` for ``_``) as the
    ``--ros-args -p`` arguments they stand for, the ROS arguments given kept after them.
    Unknown options and unknown parameters are refused (SystemExit 2 with usage)."""
    argv = list(argv)
    ros = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros = argv[:i], argv[i:]
    ap = argparse.ArgumentParser(prog="tuner", description=__doc__.splitlines()[0])
    for p in PARAMS:
        ap.add_argument("--" + p.name.replace("_", "-"), dest=p.name,
                        type=_flag if isinstance(p.default, bool) else type(p.default),
                        default=None, help=f"{p.description} [{p.default}]")
    given = {k: v for k, v in vars(ap.parse_args(argv)).items() if v is not None}
    it = iter(ros)
    for tok in it:
        if tok in ("-p", "--param"):
            name = next(it, "").partition(":=")[0]
            if name not in DEFAULTS and name != "use_sim_time":
                ap.error(f"unknown parameter {name!r}; known: {', '.join(DEFAULTS)}")
    args = ["--ros-args"] if given else []
    for k, v in given.items():
        if isinstance(DEFAULTS[k], bool):
            v = "true" if v else "false"
        elif isinstance(DEFAULTS[k], str):
            # rcl reads a -p value as YAML: quoted, "191" stays the string a text
            # parameter (attach, config, output_dir) needs.
            v = "'" + str(v).replace("'", "''") + "'"
        args += ["-p", f"{k}:={v}"]
    return args + ros


def _flag(text: str) -> bool:
    if text.lower() not in ("true", "false"):
        raise argparse.ArgumentTypeError(f"true or false, got {text!r}")
    return text.lower() == "true"


def validate(o: dict) -> None:
    if o["mode"] not in ("per_axis", "joint"):
        raise ValueError(f"mode must be per_axis or joint, got {o['mode']!r}")
    if (o["gain_low"], o["gain_high"]) != (0.0, 0.0) and \
            not (0.0 < o["gain_low"] < o["gain_high"]):
        raise ValueError("need 0 < gain_low < gain_high (gains must stay positive), or "
                         "both 0 for the gains' declared ranges")
    attach = opt.attach_list(o["attach"])
    opt.scheduler(o["scheduler"], attach)
    opt.workers(o["workers"], attach or o["scheduler"])
    opt.estimator(o["estimator"])
    opt.episode_duration(o["episode_duration"])
    opt.episode_timeout(o["episode_timeout"])
    opt.output_dir(o["output_dir"])
    Tuner(o)          # the loops, what to tune, and the mode together (ValueError)


def space_of(o: dict, config: str | None = None) -> GeneSpace:
    return GeneSpace.of(o["position"], o["attitude"], o["tune"], config)


RETRIES = 2                  # times the engine flies again an episode whose graph broke


class Tuner:
    """The GA bookkeeping, separate from the workers so a test can drive it in-process."""

    def __init__(self, o: dict, space: GeneSpace | None = None):
        self.o = o
        self.space = space or space_of(o)          # ValueError for a bad loop or tune
        self.n = len(self.space)
        lo, hi = (np.array(b, dtype=float) for b in self.space.bounds())
        if (o["gain_low"], o["gain_high"]) != (0.0, 0.0):
            lo, hi = np.full(self.n, o["gain_low"]), np.full(self.n, o["gain_high"])
        self.axes = None if o["mode"] == "joint" else self.space.axes()
        if o["mode"] != "joint" and self.axes is None:
            raise ValueError(f"mode per_axis needs gains that each act on one axis; "
                             f"{', '.join(self.space.names())} do not all: use mode joint")
        if self.axes is None:
            self.gas = {"all": SteadyStateGA(lo, hi, GaConfig(population=o["population"],
                                                                seed=o["seed"]))}
        else:
            # One generator per sub-GA, derived from the seed (independent streams).
            self.gas = {ax: SteadyStateGA(lo[idx], hi[idx],
                                          GaConfig(population=o["population"],
                                                   seed=o["seed"] * 1000 + k))
                        for k, (ax, idx) in enumerate(self.axes.items())}
        self.pending_initial = self._initial()

    def _initial(self) -> list:
        if self.axes is None:
            return [g for g in self.gas["all"].initial()]
        parts = {ax: self.gas[ax].initial() for ax in self.axes}
        return [self._join({ax: parts[ax][i] for ax in self.axes})
                for i in range(self.o["population"])]

    def _join(self, parts: dict) -> np.ndarray:
        g = np.zeros(self.n)
        for ax, idx in self.axes.items():
            g[idx] = parts[ax]
        return g

    def next_batch(self, n: int) -> list:
        if self.pending_initial:
            batch, self.pending_initial = self.pending_initial[:n], self.pending_initial[n:]
            return batch
        if self.axes is None:
            return self.gas["all"].offspring(n)
        parts = {ax: self.gas[ax].offspring(n) for ax in self.axes}
        return [self._join({ax: parts[ax][i] for ax in self.axes}) for i in range(n)]

    def tell(self, genes: np.ndarray, result: dict) -> None:
        if self.axes is None:
            self.gas["all"].insert(genes, result["total"], result)
            return
        for ax, idx in self.axes.items():
            self.gas[ax].insert(np.asarray(genes)[idx], result[ax], result)

    def best(self) -> tuple:
        """(gains, fitness) of the best combination found."""
        if self.axes is None:
            b = self.gas["all"].best()
            return b.genes, b.fitness
        parts = {ax: self.gas[ax].best() for ax in self.axes}
        return (self._join({ax: parts[ax].genes for ax in self.axes}),
                sum(p.fitness for p in parts.values()))

    def median(self) -> float:
        return float(sum(ga.median_fitness() for ga in self.gas.values()))


def plot_history(path: Path, rows: list, base: float) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ep = [r["episode"] for r in rows]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogy(ep, [r["total"] for r in rows], ".", color="0.6", label="episode")
    ax.semilogy(ep, [r["best_total"] for r in rows], "b-", label="best so far")
    ax.semilogy(ep, [r["median_total"] for r in rows], "g--", label="population median")
    ax.axhline(base, color="r", ls=":", label="baseline gains")
    ax.set_xlabel("episode")
    ax.set_ylabel("fitness (ITAE + penalties)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def check_attached(o: dict) -> dict:
    """domain -> (position, attitude, estimator) of every ``attach`` domain, each a worker
    graph of the tuned pair on the tuning's estimator (LookupError: none within
    ATTACH_PROBE_S s; ValueError: another pair or estimator; OptionError: episodes on the
    estimator and no graph for them, options.estimator_graphs)."""
    from quad_ga_tuner.episodes import graph_kind
    out = {}
    for d in opt.attach_list(o["attach"]):
        kind = graph_kind(d, timeout=opt.ATTACH_PROBE_S)
        if kind != (o["position"], o["attitude"], o["estimator"]):
            raise ValueError(f"the worker graph in domain {d} flies {_kind(*kind)}, not "
                             f"the tuned {_kind(o['position'], o['attitude'], o['estimator'])}")
        out[d] = kind
    opt.estimator_graphs(o["estimator"], o["workers"], o["scheduler"],
                         [k[2] for k in out.values()])
    return out


def _kind(position: str, attitude: str, estimator: str) -> str:
    return f"{position}+{attitude} " + (f"on the estimator {estimator}" if estimator
                                        else "without an estimator")


def _jobs(o: dict, space: GeneSpace, batch: list, log_dir, attach: dict) -> list:
    from quad_ga_tuner.engine import Job
    from quad_ga_tuner.fitness import FitnessSpec
    return [Job(o["position"], o["attitude"], o["config"], o["episode_duration"],
                o["episode_timeout"], gains=tuple(float(v) for v in g), space=space,
                spec=FitnessSpec(), log_dir=log_dir, attach=attach, compose=o["compose"],
                estimator=o["estimator"])
            for g in batch]


def _flown(r: dict | None) -> dict:
    """A tuning episode the engine could not fly (retries spent) scores as failed."""
    if r is None or r.get("outcome") != "not_flown":
        return r
    from quad_ga_tuner.fitness import failed
    return {**failed(r["reason"]), "worker": "", "wall_s": 0.0}


def _run_ga(o, engine, space, log_dir, say, report, stop, out: Path, attached: dict):
    """The baseline, then generations of ``batch`` candidates; (tuner, rows, baseline
    genes, baseline result, the generations' wall s (their episodes per minute: the
    baseline, the graphs' start and the files written after are not in it), where the
    episodes' time went: quad_ga_tuner.engine.breakdown) or None when interrupted."""
    from quad_bringup.graph import cpu_s
    from quad_ga_tuner.engine import Progress, breakdown
    pair = (o["position"], o["attitude"])
    timings: list = []
    t0, cpu0 = time.monotonic(), cpu_s()

    def fly(batch):
        results = engine.map(_jobs(o, space, batch, log_dir, engine.attach),
                             workers=lambda j: engine.where(pair, attached, j.estimator),
                             stop=stop)
        timings.extend(r["timing"] for r in results if r is not None and "timing" in r)
        return results
    names = space.names()
    base_g = space.baseline()
    base = _flown(fly([base_g])[0])
    if base is None:
        return None
    say(f"tuner: baseline gains {[round(float(v), 4) for v in base_g]}: fitness "
        f"{base['total']:.4g} ({base['status']})")
    report({"state": "running", "episode": 0, "episodes": o["episodes"],
            "baseline_fitness": base["total"], "output": str(out)})
    tuner = Tuner(o, space)
    tuner.tell(base_g, base)           # the baseline joins the population
    rows: list = []
    progress = Progress(o["episodes"])
    t_ga = time.monotonic()
    while len(rows) < o["episodes"]:
        if stop():
            return None
        batch = tuner.next_batch(min(o["batch"], o["episodes"] - len(rows)))
        results = fly(batch)
        if any(r is None for r in results):
            return None
        for g, r in zip(batch, map(_flown, results)):
            tuner.tell(g, r)
            best_g, best_f = tuner.best()
            rows.append({"episode": len(rows) + 1,
                         **{k: float(v) for k, v in zip(names, g)},
                         "total": r["total"], "x": r["x"], "y": r["y"], "z": r["z"],
                         "status": r["status"], "reason": r.get("reason", ""),
                         "worker": r["worker"], "wall_s": r["wall_s"],
                         "best_total": best_f, "median_total": tuner.median()})
        line = progress.add(len(batch))
        say(f"  episode {len(rows):4d}/{o['episodes']}  best {best_f:9.4g}  "
            f"median {tuner.median():9.4g}  ({line})")
        report({"state": "running", "episode": len(rows), "episodes": o["episodes"],
                "best_fitness": best_f, "median_fitness": tuner.median(),
                "baseline_fitness": base["total"], "episodes_per_minute": progress.rate(),
                "best_gains": [round(float(v), 6) for v in best_g], "output": str(out)})
    ga_s = time.monotonic() - t_ga
    spent = breakdown(timings, time.monotonic() - t0, engine.n_workers(), cpu_s() - cpu0)
    return tuner, rows, base_g, base, ga_s, spent


def _write(o, out: Path, space, tuner, rows, base_g, base, t0, ga_s, spent,
           lost) -> tuple:
    names = space.names()
    wall = time.monotonic() - t0
    best_g, best_f = tuner.best()
    space.write(out / "gains.yaml", best_g)
    with open(out / "history.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot_history(out / "convergence.png", rows, base["total"])
    from quad_bringup.runfolder import write_json
    write_json(out / "summary.json", {
        "episodes": len(rows), "wall_time_s": wall,
        "episodes_per_minute": len(rows) / max(1e-9, ga_s / 60.0),
        "gains": names, "best_gains": [float(v) for v in best_g], "best_fitness": best_f,
        "baseline_gains": [float(v) for v in base_g], "baseline_fitness": base["total"],
        "baseline_status": base["status"],
        "failed_episodes": sum(r["status"] != "finished" for r in rows),
        "lost_workers": lost, "breakdown": spent, "options": o})
    return best_g, best_f, wall


def tune(o: dict, report, stop, engine=None) -> tuple:
    """Run the GA on ``engine`` (quad_ga_tuner.engine; default: a local cluster of
    ``workers`` processes, or ``scheduler``'s); ``report(status dict)`` after every
    generation; ``stop()`` true ends it early (exit code 130). Returns (exit code,
    node -> {parameter: value} of the best gains, or None). An ``attach`` domain without
    a worker graph of the pair, or an output folder that cannot be made, is exit code 2
    before anything is written."""
    from quad_bringup.runfolder import disk_problem, make_run_dir
    from quad_ga_tuner.engine import Engine
    say = lambda *x: print(*x, file=sys.stderr, flush=True)  # noqa: E731
    refused = {"state": "refused", "episode": 0, "episodes": o["episodes"]}
    try:
        attached = check_attached(o)
    except (LookupError, ValueError) as e:
        say(f"tuner: {e}")
        report(refused)
        return 2, None
    try:
        out = make_run_dir(o["output_dir"], None, "tune")
    except OSError as e:
        say(f"tuner: cannot make the run folder under {o['output_dir']}: "
            f"{disk_problem(e) or e}")
        report(refused)
        return 2, None
    space = space_of(o, o["config"])
    own = engine is None
    t0 = time.monotonic()
    if own:
        engine = Engine(o["workers"], o["scheduler"] or None,
                        opt.attach_list(o["attach"]), RETRIES, say)
    try:
        log_dir = str(out / "logs") if engine.local else None
        say(f"tuner: {engine.n_workers()} engine worker(s), attached domains "
            f"{list(engine.attach.values())}, {o['position']} + {o['attitude']}, tuning "
            f"{', '.join(space.names())}; output {out}")
        ran = _run_ga(o, engine, space, log_dir, say, report, stop, out, attached)
        if ran is None:
            say("tuner: interrupted")
            report({"state": "interrupted", "episode": 0, "episodes": o["episodes"]})
            return 130, None
        tuner, rows, base_g, base, ga_s, spent = ran
        best_g, best_f, wall = _write(o, out, space, *ran[:4], t0, ga_s, spent,
                                      engine.lost_attached())
    finally:
        if own:
            engine.close()
    say(f"tuner: best gains {[round(float(v), 3) for v in best_g]}  fitness {best_f:.4g} "
        f"(baseline {base['total']:.4g}); {len(rows)} episodes in {wall:.0f} s")
    report({"state": "finished", "episode": len(rows), "episodes": o["episodes"],
            "best_fitness": best_f, "median_fitness": tuner.median(),
            "baseline_fitness": base["total"],
            "best_gains": [round(float(v), 6) for v in best_g],
            "output": str(out / "gains.yaml")})
    print(out / "gains.yaml", flush=True)
    return 0, space.values(best_g)


class TunerNode(Node):
    """/tuner: the settings as parameters, the GA in a thread of its own (the executor keeps
    answering parameter requests), the progress on ~/progress."""

    def __init__(self):
        super().__init__("tuner")
        self.values = declare(self, list(PARAMS), validate, lambda v: None)
        self.done = False
        self.exit_code = 0
        self._stop = threading.Event()
        self._pub = self.create_publisher(DiagnosticStatus, "~/progress", QOS_LATCHED)
        self._thread = threading.Thread(target=self._run, name="tuner", daemon=True)
        self._thread.start()

    def _report(self, status: dict) -> None:
        st = DiagnosticStatus(name=self.get_fully_qualified_name(), hardware_id="quad")
        st.level = DiagnosticStatus.OK if status["state"] != "interrupted" \
            else DiagnosticStatus.WARN
        best = status.get("best_fitness")
        st.message = (f"{status['state']}: episode {status['episode']}/{status['episodes']}"
                      + (f", best fitness {best:.4g}" if best is not None else ""))
        st.values = [KeyValue(key=k, value=str(v)) for k, v in status.items()]
        self._pub.publish(st)

    def _run(self) -> None:
        try:
            self.exit_code, _ = tune(dict(self.values), self._report, self._stop.is_set)
        except Exception:        # noqa: BLE001 (a bug: its traceback belongs in the log)
            import traceback
            traceback.print_exc()
            self.exit_code = 1
        finally:
            self.done = True

    def on_shutdown(self) -> None:
        """Ctrl-C: the GA stops after the episodes under way, the workers' graphs end."""
        self._stop.set()
        self._thread.join(timeout=300)
        if self._thread.is_alive():
            self.exit_code = 130
        elif self.exit_code == 0 and not self.done:
            self.exit_code = 130


def main(argv=None) -> int:
    from quad_core.node_tools import run
    argv = sys.argv[1:] if argv is None else argv
    return run(TunerNode, [sys.argv[0], *options(argv)])


if __name__ == "__main__":
    raise SystemExit(main())

"""One episode as a task of the engine (quad_ga_tuner.engine): a :class:`Job` in, a small
record out, flown on a private graph of the machine the task runs on.

Every engine worker process keeps one graph (quad_ga_tuner.episodes.Worker: the four nodes
in a ROS domain of its own, localhost discovery) from its first episode on and resets it
between episodes. The nodes are forked by graph.py's spawner with PR_SET_PDEATHSIG, so they
die with the worker process however it dies (kill -9 too). A graph that broke under an
episode (a node died, a service or the episode did not answer in time) is dropped; the next
episode starts a new one. A job of another pair, or with another state estimator
(``estimator``: the plant's sensors on and the estimator node in the graph, a read-only
choice of the plant's), or of another kind (a tuning's and a campaign's episodes record
different topics: :func:`recorded_keys`), replaces the graph; a graph left idle for
GRAPH_IDLE_S s is stopped (the coordinator that sent the jobs may be gone).

A job can name, for some engine workers (by their name), the ROS domain of a graph started
elsewhere (``worker_graph``, ``--attach``): those workers fly it over DDS instead of a
graph of their own. An attached graph that is lost closes its engine worker, so the engine
sends that worker's episodes to the others.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import re
import threading
import time
from pathlib import Path

GRAPH_IDLE_S = 20.0      # s without an episode before a worker process stops its graph


class GraphLost(RuntimeError):
    """The episode's graph broke under it: the engine flies the episode again."""


@dataclass(frozen=True)
class Job:
    """One episode. ``params``: node -> {parameter: value} (seed, condition, trajectory,
    the campaign's gains); ``gains``: a vector of ``space`` (tuning), scored with ``spec``;
    otherwise the campaign's metrics from ``window`` s on. ``keep_table``: return the
    flight table too. ``attach``: engine worker name -> ROS domain of an attached graph.
    ``estimator``: one of quad_core.contract.ESTIMATORS flies the episode on its estimate
    (the plant's sensors on), "" on the plant's state."""
    position: str
    attitude: str
    config: str = "tuned"
    duration: float = 20.0
    timeout: float = 120.0
    params: dict = field(default_factory=dict)
    gains: tuple | None = None
    space: object = None
    spec: object = None
    window: float = 5.0
    keep_table: bool = False
    log_dir: str | None = None
    attach: dict = field(default_factory=dict)
    tag: str = ""
    compose: bool = True     # a spawned graph in one container process (Worker)
    estimator: str = ""


class _Graph:
    """This process's graph (a quad_ga_tuner.episodes.Worker) and its idle watch."""

    def __init__(self):
        self.lock = threading.RLock()
        self.worker = None
        self.key = None
        self.last = time.monotonic()
        self.lost: set = set()
        self._watch = None
        self.started_s = 0.0     # s the last get() took to start a graph (0: reused one)

    def get(self, job: Job, domain: int | None):
        t0 = time.monotonic()
        from quad_ga_tuner.episodes import Worker     # rclpy's import: part of the start
        recorded = recorded_keys(job)
        key = (job.position, job.attitude, job.config, domain, job.log_dir, job.compose,
               job.estimator, recorded)
        if self.worker is not None and self.key != key:
            self.close()
        self.started_s = 0.0
        if self.worker is None:
            log = Path(job.log_dir) if job.log_dir else None
            # The engine worker's name in the node's name and log folder: ROS names
            # take letters, digits and underscores only (a Dask name may be an address).
            name = re.sub(r"\W", "_", str(_name()))
            self.worker = Worker(name, job.config, episode_duration=job.duration,
                                 episode_timeout=job.timeout, log_dir=log, domain=domain,
                                 spawn=domain is None, position=job.position,
                                 attitude=job.attitude, space=job.space,
                                 compose=job.compose, estimator=job.estimator,
                                 recorded=recorded)
            self.key = key
            self.started_s = time.monotonic() - t0
        w = self.worker
        w.duration, w.timeout = job.duration, job.timeout
        if job.space is not None:
            w.space = job.space
        if job.spec is not None:
            w.spec = job.spec
        if self._watch is None:
            self._watch = threading.Thread(target=self._idle, name="graph_idle", daemon=True)
            self._watch.start()
        return w

    def close(self) -> None:
        with self.lock:
            if self.worker is not None:
                self.worker.close()
            self.worker, self.key = None, None

    def _idle(self) -> None:
        while True:
            time.sleep(1.0)
            with self.lock:
                if self.worker is not None and time.monotonic() - self.last > GRAPH_IDLE_S:
                    self.close()


_GRAPH = _Graph()


def recorded_keys(job: Job) -> tuple:
    """What the episode's recorder takes (quad_bringup.flight_table keys): what the
    tuner's fitness reads for a tuning job, what the campaign's metrics read otherwise."""
    if job.gains is not None:
        from quad_ga_tuner.fitness import RECORDED
    else:
        from quad_ga_tuner.campaign import RECORDED
    return RECORDED


def close_graph() -> None:
    """Stop this process's graph (the engine runs it on every worker at the end)."""
    _GRAPH.close()


def _name():
    """This engine worker's name (a LocalCluster's are 0, 1, ...); 0 outside one."""
    try:
        from distributed import get_worker
        return get_worker().name
    except (ImportError, ValueError):
        return 0


def _attached_domain(job: Job):
    return job.attach.get(_name()) if job.attach else None


def _lose(domain) -> None:
    """An attached graph is gone: this engine worker takes no more episodes."""
    _GRAPH.lost.add(domain)
    from distributed import get_worker
    w = get_worker()
    w.loop.add_callback(w.close, nanny=True, reason=f"attached graph {domain} lost")


def run(job: Job) -> dict:
    """Fly ``job`` on this process's graph: the tuner's scores (``gains`` given) or the
    campaign's metrics, with ``worker`` (this process's graph: host, ROS domain),
    ``wall_s`` and ``timing`` (where the time went: :func:`timing`). GraphLost when the
    graph broke under a campaign episode or an attached graph was lost (the engine retries
    it); a refused or failed episode is a record."""
    domain = _attached_domain(job)
    if domain in _GRAPH.lost:
        raise GraphLost(f"attached graph in domain {domain} is lost")
    with _GRAPH.lock:
        t0 = time.monotonic()
        try:
            w = _GRAPH.get(job, domain)
            w.timing = {}
            out = _tune(w, job) if job.gains is not None else _campaign(w, job)
        finally:
            _GRAPH.last = time.monotonic()
        out["wall_s"] = time.monotonic() - t0
        out["timing"] = timing(w.timing, _GRAPH.started_s, out["wall_s"])
        return out


def timing(episode: dict, started_s: float, wall_s: float) -> dict:
    """An episode task's time: the graph's start when this task started one
    (``graph_start_s``: rclpy's import, the processes, until the graph's topics are
    matched; with the stop of a graph it replaced), the episode's phases
    (quad_ga_tuner.episodes.Worker: ``connect_s`` (on a reused graph), ``setup_s``
    (parameters and resets), ``flight_s``, ``record_s`` (every step recorded),
    ``table_s``), the scoring (``score_s``) and what is left (``other_s``), and the CPU s
    of the graph and of the engine worker process over the episode."""
    out = {"graph_start_s": started_s, **episode}
    if started_s:            # a new graph: the wait for its topics is part of its start
        out["graph_start_s"] += out.get("connect_s", 0.0)
        out["connect_s"] = 0.0
    phases = [k for k in out if k.endswith("_s") and not k.endswith("cpu_s")]
    out["other_s"] = max(0.0, wall_s - sum(out[k] for k in phases))
    out["wall_s"] = wall_s
    return out


def _where(w) -> str:
    import socket
    return (f"worker {_name()} on {socket.gethostname()}, domain {w.domain}"
            + ("" if w.spawn else " (attached)"))


def _broken(w, e) -> None:
    """Drop a graph that broke (the next episode starts a new one); an attached one is
    lost. Raises GraphLost for an attached graph."""
    domain = None if w.spawn else w.domain
    _GRAPH.close()
    if domain is not None:
        _lose(domain)
        raise GraphLost(f"attached graph in domain {domain} lost: {e}")


def _tune(w, job: Job) -> dict:
    from quad_ga_tuner.episodes import EpisodeError
    res = w.evaluate(list(job.gains))
    res["worker"] = _where(w)
    if res.get("broken"):
        _broken(w, EpisodeError(res["reason"], True))
    return res


def _campaign(w, job: Job) -> dict:
    from quad_ga_tuner import campaign as C
    from quad_ga_tuner.episodes import EpisodeError
    where = _where(w)
    try:
        st, table = w.run_episode(None, job.params)
    except EpisodeError as e:
        if not e.broken:
            return {"outcome": "not_flown", "reason": str(e), "worker": where}
        _broken(w, e)
        raise GraphLost(f"{where}: {e}") from None
    t0 = time.monotonic()
    out = C.episode_metrics(table, st, job.window)
    if job.estimator:
        out.update(w.estimation_errors())
    w.timing["score_s"] = time.monotonic() - t0
    out["worker"] = where
    if job.keep_table:
        out["table"] = table
    return out

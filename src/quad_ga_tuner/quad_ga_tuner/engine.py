"""The engine that schedules episodes: Dask distributed (docs/cluster.md).

``Engine(workers=N)`` starts a local cluster of N worker processes (one thread each: one
graph, one episode at a time) on this machine; ``Engine(scheduler="tcp://HOST:PORT")``
sends the same episodes to a running scheduler and its workers (``dask scheduler``,
``dask worker``). Either way an episode is a task (quad_ga_tuner.episode_task.run); the
engine queues them, retries the ones that raised (a graph that broke: ``retries`` times)
and re-runs the ones of a worker that was lost (Dask's own worker-loss handling). Results
come back in the order of the jobs, whichever worker flew which, so what is made of them
does not depend on the number of workers.
"""
from __future__ import annotations

import math
import time

from quad_ga_tuner.episode_task import Job, close_graph, run

NOT_FLOWN = "not_flown"
STOP_CHECK_S = 0.2       # s between two looks at map()'s stop() while episodes fly


def fmt_duration(s: float) -> str:
    s = max(0, int(round(s)))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
    """Episodes done / total, episodes per minute, ETA: one line, the way engines say it."""

    def __init__(self, total: int):
        self.total = total
        self.done = 0
        self.t0 = time.monotonic()

    def add(self, n: int = 1) -> str:
        self.done += n
        return self.line()

    def rate(self) -> float:
        return self.done / max(1e-9, (time.monotonic() - self.t0) / 60.0)

    def line(self) -> str:
        r = self.rate()
        eta = (self.total - self.done) / r * 60.0 if r > 0 else float("inf")
        eta_s = fmt_duration(eta) if eta != float("inf") else "?"
        return (f"{self.done}/{self.total} episodes  {r:5.1f} episodes/min  "
                f"ETA {eta_s}")


def breakdown(timings: list, wall_s: float, workers: int, coordinator_cpu_s: float) -> dict:
    """Where a run's time went, from its episode tasks' ``timing``
    (quad_ga_tuner.episode_task.timing) over ``wall_s`` s on ``workers`` engine workers:
    the mean wall s per episode of each phase, the graphs started and their mean start (wall
    s, and CPU s of their processes), the CPU s per episode of the graph, of the engine
    worker process and of the coordinator (``coordinator_cpu_s`` in all: the client, and a
    local cluster's scheduler and nannies), and ``busy_share``, the share of the workers'
    time spent in episode tasks (the rest is the engine's: queueing, sending, results)."""
    n = len(timings)
    if not n:
        return {"episodes": 0}

    def mean(key, among=timings):
        vals = [t[key] for t in among if key in t and math.isfinite(t[key])]
        return sum(vals) / len(vals) if vals else None
    phases = [k for k in dict.fromkeys(k for t in timings for k in t)
              if k.endswith("_s") and not k.endswith("cpu_s") and k != "graph_start_s"]
    starts = [t for t in timings if t.get("graph_start_s")]
    return {
        "episodes": n,
        "mean_s": {k: mean(k) for k in phases},
        "graph_starts": len(starts),
        "graph_start_s": mean("graph_start_s", starts),
        "graph_start_cpu_s": mean("graph_start_cpu_s"),
        "cpu_per_episode_s": {"graph": mean("graph_cpu_s"),
                              "engine_worker": mean("worker_cpu_s"),
                              "coordinator": coordinator_cpu_s / n},
        "busy_share": sum(t.get("wall_s", 0.0) for t in timings)
        / max(1e-9, wall_s * max(1, workers)),
    }


class Engine:
    """A Dask client on a local cluster (``scheduler`` None) or on ``scheduler``.
    ``attach``: ROS domains of graphs started elsewhere; each gets a local worker process
    of its own that flies it over DDS (local cluster only)."""

    def __init__(self, workers: int = 1, scheduler: str | None = None, attach=(),
                 retries: int = 2, say=print):
        import dask
        from distributed import Client, LocalCluster
        dask.config.set({"distributed.scheduler.allowed-failures": max(3, retries + 1)})
        self.retries = retries
        self.cluster = None
        self.spawned = list(range(workers))
        self.attach = {workers + j: d for j, d in enumerate(attach)}
        if scheduler is None:
            self.cluster = LocalCluster(n_workers=workers + len(self.attach),
                                        threads_per_worker=1, processes=True,
                                        dashboard_address=":0", silence_logs=40)
            self.client = Client(self.cluster)
        else:
            self.client = Client(scheduler, timeout=30)
        self.local = scheduler is None
        say(f"engine: dask scheduler {self.client.scheduler.address}, "
            f"{self.n_workers()} worker(s); dashboard {self.client.dashboard_link}")

    def n_workers(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))

    def names(self) -> set:
        return {w["name"] for w in self.client.scheduler_info()["workers"].values()}

    def where(self, pair: tuple, attached: dict, estimator: str = "") -> list | None:
        """The engine workers that may fly ``pair`` with ``estimator`` ("" for none): the
        spawning ones and the attached graphs of that pair and estimator (``attached``:
        domain -> (position, attitude, estimator), episodes.graph_kind); None (any) when
        nothing is attached."""
        if not self.attach:
            return None
        return self.spawned + [n for n, d in self.attach.items()
                               if attached.get(d) == (*pair, estimator)]

    def map(self, jobs: list, on_done=None, workers=None, stop=lambda: False) -> list:
        """Run ``jobs`` (Job), return their results in the jobs' order. A job that could
        not be flown (retries spent, or its workers lost) is {"outcome": "not_flown",
        "reason": ...}. ``on_done(index, result)`` as each one ends; ``workers(job)``: the
        engine worker names that may run it (None: any). ``stop()`` true: the jobs not
        yet begun are cancelled and stay None."""
        out: list = [None] * len(jobs)
        pending = {}
        for i, j in enumerate(jobs):
            allowed = workers(j) if workers else None
            if allowed == []:
                with_ = f" with the estimator {j.estimator}" if j.estimator else ""
                out[i] = {"outcome": NOT_FLOWN, "reason": f"no engine worker flies "
                                                          f"{j.position}+{j.attitude}{with_}"}
                continue
            where = {} if allowed is None else {"workers": allowed}
            pending[i] = self.client.submit(run, j, pure=False, retries=self.retries,
                                            **where)
        while pending:
            if stop():
                self.client.cancel(list(pending.values()))
                break
            self._first_done(list(pending.values()))
            done = [i for i, f in pending.items() if f.done()]
            for i in done:
                f = pending.pop(i)
                try:
                    out[i] = f.result()
                except Exception as e:    # noqa: BLE001 (the engine's verdict, as a record)
                    out[i] = {"outcome": NOT_FLOWN, "reason": f"{type(e).__name__}: {e}"}
                if on_done is not None:
                    on_done(i, out[i])
        return out

    def _first_done(self, futures: list) -> None:
        """Until one of ``futures`` is done, or STOP_CHECK_S passed (``stop`` is looked at
        that often): a result is taken as it comes, not at the next look."""
        from distributed import wait
        from distributed.client import FuturesCancelledError
        try:
            wait(futures, timeout=STOP_CHECK_S, return_when="FIRST_COMPLETED")
        except (TimeoutError, FuturesCancelledError):
            pass

    def lost_attached(self) -> list:
        """Domains of attached graphs whose engine worker is gone."""
        names = self.names()
        return [d for n, d in self.attach.items() if n not in names]

    def close(self) -> None:
        """A local cluster's graphs are stopped (SIGINT to their nodes), then its workers.
        A cluster's workers may serve other coordinators: their graphs stop when idle
        (episode_task.GRAPH_IDLE_S)."""
        if self.cluster is not None:
            try:
                self.client.run(close_graph)
            except Exception:             # noqa: BLE001 (workers gone: nothing to close)
                pass
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


__all__ = ["Engine", "Job", "Progress", "NOT_FLOWN", "breakdown", "fmt_duration"]

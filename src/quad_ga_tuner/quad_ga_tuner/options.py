"""The coordinators' settings, checked in one place: ``tune``, ``compare`` and
``worker_graph`` ask these functions, so one value is refused the same way, with the same
reason, by all three, before anything is created or started. ROS-free.

Each check returns the value it accepted (converted) or raises :class:`OptionError` (a
ValueError) whose message names the option and says why.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

from quad_core.contract import ESTIMATORS
from quad_core.environment import (MAX_DOMAIN_ID, RosEnvironmentError, check_domain_id,
                                   check_ros_environment)
from quad_ga_tuner.campaign import TRAJECTORIES, error_window

MAX_WORKERS = 64                  # graphs spawned by one coordinator
EPISODE_DURATION = (0.5, 3600.0)  # s of simulated flight per episode
EPISODE_TIMEOUT = (1.0, 86400.0)  # s (wall) before an episode counts as hung
ATTACH_PROBE_S = 15.0             # s an attached domain has to show its worker graph


class OptionError(ValueError):
    """A coordinator setting that cannot work; the message says which and why."""


def _number(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"{what} {value!r} is not a number") from None
    if not math.isfinite(v):
        raise OptionError(f"{what} {value!r} is not a finite number")
    return v


def _in_range(value, bounds: tuple, what: str, unit: str = "s") -> float:
    v = _number(value, what)
    lo, hi = bounds
    if not lo <= v <= hi:
        raise OptionError(f"{what} {v:g} {unit}: must be in [{lo:g}, {hi:g}] {unit}")
    return v


def domain_id(value, what: str = "--domain-id") -> int:
    """A ROS_DOMAIN_ID (quad_core.environment.check_domain_id)."""
    try:
        return check_domain_id(value, what)
    except RosEnvironmentError as e:
        raise OptionError(str(e)) from None


def attach_list(text, what: str = "attach") -> list:
    """"42,43" (or a single int) -> [42, 43]: each a ROS_DOMAIN_ID, none twice."""
    out = []
    for d in (x.strip() for x in str(text if text is not None else "").split(",")):
        if not d:
            continue
        try:
            i = check_domain_id(d, what)
        except RosEnvironmentError:
            raise OptionError(f"{what}: {d!r} is not a ROS_DOMAIN_ID "
                              f"(0..{MAX_DOMAIN_ID})") from None
        if i in out:
            raise OptionError(f"{what}: domain {i} is listed twice")
        out.append(i)
    return out


def workers(n, attach: list, what: str = "workers") -> int:
    """Graphs to spawn: 0..MAX_WORKERS, and at least one graph in all (spawned or
    attached)."""
    if isinstance(n, bool) or not isinstance(n, int):
        raise OptionError(f"{what} {n!r} is not an integer")
    if not 0 <= n <= MAX_WORKERS:
        raise OptionError(f"{what} {n}: must be in [0, {MAX_WORKERS}] (each is a graph of "
                          f"four nodes)")
    if n == 0 and not attach:
        raise OptionError("need at least one worker (workers >= 1 or attach)")
    return n


def estimator(name, what: str = "estimator") -> str:
    """"" (the controllers fly the plant's state) or one of quad_core.contract.ESTIMATORS."""
    v = str(name if name is not None else "").strip()
    if v and v not in ESTIMATORS:
        raise OptionError(f"{what} {v!r}: one of {', '.join(ESTIMATORS)}, or empty for none")
    return v


def estimator_graphs(needed: str, n: int, address, attached=(),
                     what: str = "workers") -> None:
    """Episodes on the estimator ``needed`` (one of ESTIMATORS; "" for none) need graphs
    that start it: spawned here or by a scheduler's workers, or ``attached`` ones (the
    estimators of the attached graphs, "" for one without: ``worker_graph --estimator``
    starts it)."""
    if needed and n == 0 and not str(address or "").strip() and needed not in attached:
        raise OptionError(f"{what} 0: episodes on the estimator {needed} fly on spawned "
                          f"graphs or on attached ones started with it (worker_graph "
                          f"--estimator {needed}), and no attached graph has it; need "
                          f"{what} >= 1")


def scheduler(address, attach: list, what: str = "scheduler") -> str:
    """"" (a local cluster) or tcp://HOST:PORT of a Dask scheduler; attached graphs are
    driven from this machine's local cluster, so not with a scheduler elsewhere."""
    a = str(address or "").strip()
    if not a:
        return ""
    host, colon, port = a.removeprefix("tcp://").rpartition(":")
    if not a.startswith("tcp://") or not colon or not host or not port.isdigit() \
            or not 0 < int(port) < 65536:
        raise OptionError(f"{what} {a!r}: write tcp://HOST:PORT (e.g. tcp://10.0.0.1:8786)")
    if attach:
        raise OptionError(f"{what}: attach drives graphs from this machine's local "
                          f"workers; not with {what}")
    return a


def episode_timeout(value, what: str = "episode_timeout") -> float:
    return _in_range(value, EPISODE_TIMEOUT, what)


def episode_duration(value, what: str = "episode_duration") -> float:
    return _in_range(value, EPISODE_DURATION, what)


def campaign_duration(value, trajectories, what: str = "--duration") -> float:
    """An episode of the campaign: in EPISODE_DURATION and longer than the start of every
    trajectory's metric window (campaign.error_window), or it would have no error to
    report."""
    v = episode_duration(value, what)
    for t in trajectories:
        if t in TRAJECTORIES and v <= error_window(t):
            raise OptionError(f"{what} {v:g} s: the errors of {t} are taken from t = "
                              f"{error_window(t):g} s on; need {what} > "
                              f"{error_window(t):g}")
    return v


def output_dir(path, what: str = "output_dir") -> Path:
    """A folder that is, or can be made, writable by this process: the nearest existing
    part of ``path`` must be a folder we may write in. Nothing is created."""
    p = Path(str(path)) if path is not None else Path("")
    if not str(path or "").strip():
        raise OptionError(f"{what} must not be empty")
    q = p if p.is_absolute() else Path.cwd() / p
    while not os.path.lexists(q) and q.parent != q:
        q = q.parent
    if not q.is_dir():
        raise OptionError(f"{what} {path}: {q} is not a folder")
    if not os.access(q, os.W_OK | os.X_OK):
        raise OptionError(f"{what} {path}: cannot write in {q} (permission denied)")
    return p


def environment(env=None) -> None:
    """The process environment rclpy needs (quad_core.environment.check_ros_environment)."""
    try:
        check_ros_environment(env)
    except RosEnvironmentError as e:
        raise OptionError(f"environment: {e}") from None

"""Keeping every step of an episode: the one bookkeeping both recordings share (ROS-free).

Whichever subscriptions deliver the lockstep topics to the launcher (the MCAP recorder's,
or the flight table's own without ``--record``) file each message's stamp here. The keeper
knows, per stepped topic, the stamps held contiguously from the episode's start and the
ones above a hole; from that it says up to which stamp every topic holds every step (what
``record_ack`` acknowledges and the plant's ``record_window`` waits for) and which steps to
ask for again on ``record_replay`` (quad_core.replay.ReplayCache answers on ``replay/<topic>``).
It reads no clock of its own: the time of a repair is given.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
import threading

ASK_EVERY = 0.25     # s (wall) between two requests for the same topic's missing steps


class StepKeeper:
    """Per topic (any hashable name), the steps held of the latest episode on the grid
    ``start + k * period_ns``; a topic of ``grids`` (topic -> (period, offset), ns:
    quad_core.contract.frame_grids) has its frames on ``start + offset + k * period``
    instead, the one of k delivered with the step at ``start + k * period``. ``optional``
    topics (the ground truth: published only with sensor noise on) are neither waited for
    nor asked for before their first message. Only topics that are ``track``-ed count (a
    topic the recording has no channel for is not waited for)."""

    def __init__(self, period_ns: int, topics: Iterable, optional: Iterable = (),
                 ask_every: float = ASK_EVERY, grids: dict | None = None):
        self.period_ns = period_ns
        self.topics = tuple(topics)
        self.grids = {t: (period_ns, 0) for t in self.topics}
        self.grids.update({t: g for t, g in (grids or {}).items() if t in self.grids})
        self.optional = frozenset(optional)
        self.ask_every = ask_every
        self.lock = threading.Lock()
        self.tracked: set = set()
        self.start_ns: int | None = None
        self.contig: dict = {}          # topic -> the last stamp held contiguously
        self.above: dict = {t: set() for t in self.topics}   # stamps above a hole
        self.filed: dict = dict.fromkeys(self.topics, 0)     # messages filed per topic
        self.want_ns = -1               # stamps up to here must be held (the end)
        self.asked: dict = {}           # topic -> time of its last request
        self.requests = 0

    def track(self, topic) -> None:
        """``topic`` is recorded from now on: it counts for :meth:`settled_ns`."""
        with self.lock:
            self.tracked.add(topic)

    def start(self, start_ns: int) -> None:
        """The episode's first stamp; a different one starts the grid anew (a new
        episode), the same one again changes nothing. The stamps of the new episode filed
        before its start was known stay held, those a previous episode's run took in too
        (a plant reuses no stamp: quad_core.lockstep.Lockstep.next_start_ns, on the same
        grid, so the state of the new episode's first step, come before its tick, was
        just the next step of the old run)."""
        with self.lock:
            if start_ns == self.start_ns:
                return
            self.start_ns = start_ns
            self.want_ns = -1
            for t in self.topics:
                p, off = self.grids[t]
                first = start_ns + off
                self.above[t] = {s for s in self.above[t] if s >= first}
                run = self.contig.get(t)
                self.contig[t] = run if run is not None and run >= first \
                    and (run - first) % p == 0 else first - p
                self._advance(t)

    def has(self, topic, stamp: int) -> bool:
        with self.lock:
            c = self.contig.get(topic)
            return (c is not None and stamp <= c) or stamp in self.above[topic]

    def file(self, topic, stamp: int) -> None:
        """``topic`` holds ``stamp`` now (a topic the keeper does not keep is ignored)."""
        if topic not in self.filed:
            return
        with self.lock:
            self.filed[topic] += 1
            c = self.contig.get(topic)
            if c is None or stamp > c:
                self.above[topic].add(stamp)
                if c is not None:
                    self._advance(topic)

    def _advance(self, topic) -> None:
        above, c, step = self.above[topic], self.contig[topic], self.grids[topic][0]
        for s in [s for s in above if s <= c]:
            above.discard(s)
        while c + step in above:
            c += step
            above.discard(c)
        self.contig[topic] = c

    def settled_ns(self) -> int:
        """Every tracked topic (the optional ones aside) holds every step up to this stamp
        (-1 before the episode's start is known)."""
        with self.lock:
            if self.start_ns is None:
                return -1
            vals = [self._held_to(t) for t in self.topics
                    if t in self.tracked and t not in self.optional]
            return min(vals) if vals else -1

    def _held_to(self, topic) -> int:
        """The step up to which ``topic`` holds everything delivered: its next frame comes
        with the step at (the last held) - offset + period."""
        p, off = self.grids[topic]
        return self.contig[topic] - off + p - self.period_ns

    def _last_due(self, topic, step_ns: int) -> int:
        """The stamp of ``topic``'s last frame delivered at or before the step ``step_ns``
        (-1 before the episode's start)."""
        if step_ns < self.start_ns:
            return -1
        p, off = self.grids[topic]
        return self.start_ns + off + (step_ns - self.start_ns) // p * p

    def complete(self, ns: int) -> bool:
        """True once every tracked topic holds every step up to ``ns`` (the last step);
        from now on the steps up to ``ns`` are asked for even where no later stamp
        shows a hole."""
        with self.lock:
            self.want_ns = max(self.want_ns, ns)
        return self.settled_ns() >= ns

    def gaps(self) -> list:
        """(topic, first missing stamp, last stamp to ask for) for each tracked topic that
        lacks a step below the newest it holds, or below the end (:meth:`complete`)."""
        with self.lock:
            if self.start_ns is None:
                return []
            out = []
            for t in self.topics:
                if t not in self.tracked or (t in self.optional and not self.filed[t]):
                    continue
                top = max(max(self.above[t], default=-1), self._last_due(t, self.want_ns))
                lo = self.contig[t] + self.grids[t][0]
                if top >= lo:
                    out.append((t, lo, top))
            return out

    def repair(self, now: float, ask: Callable, may_ask: Callable = lambda topic: True) -> None:
        """Ask again for what :meth:`gaps` finds: ``ask(topic, lo, hi)``, at most every
        ``ask_every`` s per topic and only where ``may_ask(topic)`` (a topic with a foreign
        publisher is asked for once it is gone)."""
        for t, lo, top in self.gaps():
            if not may_ask(t) or now - self.asked.get(t, -1e18) < self.ask_every:
                continue
            self.asked[t] = now
            self.requests += 1
            ask(t, lo, top)

    def counts(self) -> dict:
        """Topic -> steps it holds of the episode (contiguously or not), for the topics
        with a message."""
        with self.lock:
            if self.start_ns is None:
                return {}
            return {t: (self.contig[t] - self.start_ns - self.grids[t][1])
                    // self.grids[t][0] + 1 + len(self.above[t]) for t in self.topics
                    if t in self.tracked and self.filed[t]}

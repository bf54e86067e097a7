"""``fly``'s flight loop: start the nodes, start the plant once everything is recorded, hand
the rows over as they settle, and stop at the first reason to (the disk, the plant's
outcome, a dead node, a silent plant, the timeout).

A plant that stops publishing (stopped, hung, or gone from discovery) is noticed by
:class:`PlantWatch` (ROS-free): the plant ends every wait of its own within its timeouts and
says so on ``status``, so no word from it for longer than that, plus the DDS lease, means it
no longer runs the flight.
"""
from __future__ import annotations

from dataclasses import dataclass
import sys
import time

from quad_bringup.graph import cpu_s, rss_mb, scheduling_report, spawn_graph
from quad_core.lockstep import ENDED

REALTIME_NICE = -10      # scheduling priority of the nodes in real-time mode
REALTIME_FIFO = 10       # SCHED_FIFO priority before that (1..99; kernel IRQ threads run at 50)
RSS_WARMUP_S = 10.0      # s of simulated flight before the "start" memory sample
TAKE_EVERY_NS = 1_000_000_000     # the flight table is taken from the recorder every 1 s
LOOK_PERIOD = 0.05       # s (wall) between two looks of the flight loop
OWN_STALL_S = 1.0        # a look later than this: the launcher itself stood still

# What fly decides itself, beside the plant's outcomes (quad_core.lockstep.ENDED) and the
# disk's (DISK_FULL, DISK_ERROR in quad_bringup.runfolder): a node died, the flight took
# longer than --timeout, the plant said nothing for longer than its timeouts allow.
NODE_DIED, TIMEOUT, PLANT_SILENT = "node_died", "timeout", "plant_silent"


@dataclass(frozen=True)
class Patience:
    """How long the plant may say nothing while it still runs the flight (s, wall): the
    longest wait of its own it ends by itself (quad_core.lockstep: ``command_timeout`` for
    the answers, ``startup_timeout`` as well for the first step, ``record_timeout`` while
    it waits for this recorder), plus the DDS lease (a peer still known that long)."""

    command_timeout: float
    startup_timeout: float
    record_timeout: float
    lease: float

    @classmethod
    def of(cls, plant_values: dict, lease: float) -> "Patience":
        return cls(plant_values["command_timeout"], plant_values["startup_timeout"],
                   plant_values["record_timeout"], lease)

    def bound(self, first_step: bool, record_behind: bool) -> float:
        wait = self.command_timeout
        if first_step:
            wait = max(wait, self.startup_timeout)
        if record_behind:
            wait = max(wait, self.record_timeout)
        return wait + self.lease

    def why(self, first_step: bool, record_behind: bool) -> str:
        parts = [f"command_timeout {self.command_timeout:g} s"]
        if first_step:
            parts.append(f"startup_timeout {self.startup_timeout:g} s")
        if record_behind:
            parts.append(f"record_timeout {self.record_timeout:g} s")
        return f"the longest of {', '.join(parts)}, + DDS lease {self.lease:g} s"


class PlantWatch:
    """Counts the wall time since the plant was last heard of (a new ``status`` or a new
    state). Not counted: time the plant is held for foreign publishers (it waits for them
    as long as they stay, and its status says so), and a stall of the launcher itself (a
    look later than ``own_stall`` s: what came meanwhile is still queued)."""

    def __init__(self, patience: Patience, now: float, own_stall: float = OWN_STALL_S):
        self.patience = patience
        self.own_stall = own_stall
        self.mark = None
        self.since = now
        self.last_look = now

    def look(self, now: float, mark, first_step: bool, record_behind: bool,
             held: bool) -> str | None:
        """``mark``: what is known of the plant now (changes when it is heard of). The
        reason to end the flight once it was silent too long, else None."""
        if mark != self.mark or held or now - self.last_look > self.own_stall:
            self.mark, self.since = mark, now
        self.last_look = now
        silent = now - self.since
        if silent <= self.patience.bound(first_step, record_behind):
            return None
        return (f"the plant said nothing for {silent:.1f} s (more than "
                f"{self.patience.why(first_step, record_behind)}): it is stopped, hung or "
                f"gone from discovery")


class Supervisor:
    """The flight loop of one :class:`quad_bringup.launcher.Flight` (its ``procs``,
    ``recording``, ``run`` and the outcome it sets)."""

    def __init__(self, flight, patience: Patience):
        self.f = flight
        self.patience = patience
        self.reset = None
        self.reset_at: float | None = None   # when the plant was asked to start
        self.graph_up: float | None = None   # when the graph was connected
        self.warned = False
        self.last_print = 0.0
        self.last_flush = 0.0
        self.taken_ns = 0
        self.watch: PlantWatch | None = None  # from the first request to start

    def spawn_nodes(self) -> None:
        f = self.f
        a = f.a
        f.say(f"fly: config {a.config}, loops {a.position} + {a.attitude}, "
              f"ROS_DOMAIN_ID={f.domain}, run folder {f.run.path}")
        # Real time: the nodes are the vehicle's loop and run before other work on the
        # machine (SCHED_FIFO where the system permits it, else nice -10, else as they are;
        # the nodes block on DDS between steps, so a moderate FIFO priority leaves the
        # machine its CPUs).
        # --compose: one container process holding them all (graph.spawn_graph).
        f.procs += spawn_graph(f.specs, f.env, f.run.path / "logs", a.compose,
                               nice=0 if f.lockstep else REALTIME_NICE,
                               realtime_priority=0 if f.lockstep else REALTIME_FIFO)
        f.priority = None if f.lockstep else scheduling_report(
            f.procs, REALTIME_FIFO, REALTIME_NICE)

    def run(self) -> None:
        """Until the flight ends (``_ended``)."""
        from std_srvs.srv import Trigger
        self.reset = self.f.node.create_client(Trigger, "plant/reset")
        self.last_flush = self.f.t_start
        while True:
            time.sleep(LOOK_PERIOD)
            now = time.monotonic()
            st = dict(self.f.recording.table.status)
            self._ask_to_start(now)
            self._note_progress(now, st)
            self._take_settled()
            self._flush(now)
            if self._ended(now, st):
                break
            self._print_progress(now, st)

    def _ask_to_start(self, now: float) -> None:
        from std_srvs.srv import Trigger
        f = self.f
        if self.reset_at is None and f.recording.connected() and self.reset.service_is_ready():
            self.graph_up = self.graph_up or now
            lagging = f.recording.lagging()
            if lagging and now - self.graph_up > 10.0 and not self.warned:
                # The flight table comes through the same subscriptions: wait on.
                f.say(f"fly: still waiting for {', '.join(lagging)} to be recorded (10 s)")
                self.warned = True
            if not lagging:
                self.reset.call_async(Trigger.Request())
                self.reset_at = now
                self.watch = self.watch or PlantWatch(self.patience, now)
        elif self.reset_at is not None and f.t_first is None and now - self.reset_at > 5.0:
            self.reset_at = None      # the request or its answer got lost: ask again

    def _note_progress(self, now: float, st: dict) -> None:
        f = self.f
        if f.t_first is None and f.recording.table.last_stamp >= 0:
            f.t_first = now
            f.cpu_first = cpu(f.procs)
        if f.rss_start is None and sim_time(st) >= RSS_WARMUP_S:
            f.rss_start = rss(f.procs)

    def _take_settled(self) -> None:
        table = self.f.recording.table
        settled = min(table.last_stamp - TAKE_EVERY_NS, self.f.recording.held_ns())
        if settled - self.taken_ns > TAKE_EVERY_NS:
            # Hand the rows over as the flight goes, into flight.csv (the last second
            # stays behind, and so does every stamp a topic has not passed yet).
            self.taken_ns = settled
            self.f.take(self.taken_ns)

    def _flush(self, now: float) -> None:
        if now - self.last_flush > 1.0:
            self.f.recording.flush()
            self.f.run.check_still_there()
            self.last_flush = now

    def _ended(self, now: float, st: dict) -> bool:
        """Whether the flight is over, with the flight's ``status`` and ``message``
        saying why."""
        f = self.f
        if f.run.error(f.recording) is not None:
            f.status, f.message = f.run.outcome(f.recording)
            return True
        if st.get("outcome") in ENDED:
            f.status, f.message = st["outcome"], st.get("message", "")
            return True
        dead = [p for p in f.procs if not p.alive()]
        if dead:
            f.died = died = dead[0]
            f.status = NODE_DIED
            f.message = died.exit_message()
            return True
        silent = self._plant_silent(now, st)
        if silent:
            f.status, f.message = PLANT_SILENT, silent
            print(f"fly: {PLANT_SILENT}: {silent}; stopping the graph", file=sys.stderr,
                  flush=True)
            return True
        if now - f.t_start > f.a.timeout:
            f.status, f.message = TIMEOUT, f"no end within {f.a.timeout} s"
            return True
        return False

    def _plant_silent(self, now: float, st: dict) -> str | None:
        if self.watch is None:
            return None               # the plant has not been asked to start yet
        rec = self.f.recording
        newest = rec.table.last_stamp
        first_step = newest <= int(round(float(st.get("episode_start", "0") or 0) * 1e9))
        record_behind = rec.keeper is not None and rec.held_ns() < newest
        return self.watch.look(now, (rec.table.status_seq, newest), first_step,
                               record_behind, bool(st.get("foreign_publishers")))

    def _print_progress(self, now: float, st: dict) -> None:
        f = self.f
        if now - self.last_print > 5.0 and f.t_first is not None:
            self.last_print = now
            sim = sim_time(st)
            f.say(f"  t = {sim:7.2f} s simulated, {now - f.t_first:6.1f} s wall, "
                  f"real-time factor {sim / max(1e-9, now - f.t_first):5.1f}")


def sim_time(status: dict) -> float:
    """Simulated time into the episode, from the plant's status (NaN before the first)."""
    return float(status.get("sim_time", "nan")) - float(status.get("episode_start", 0.0))


def cpu(procs) -> dict:
    out = {p.name: p.cpu_s() for p in procs}
    out["launcher"] = cpu_s()
    return out


def rss(procs) -> dict:
    out = {p.name: p.rss_mb() for p in procs}
    out["launcher"] = rss_mb()
    return out

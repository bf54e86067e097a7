"""The plant's side of the lockstep protocol (docs/design.md, Lockstep), without ROS.

The node tells :class:`Lockstep` what happened (an answer came, the recorder acknowledged,
the watchdog fired, the graph's foreign publishers changed), each time with the wall time
``now`` of the event, and carries out what it gets back: :class:`Step` (integrate one period
with these commands, :meth:`Lockstep.advance` first, :meth:`Lockstep.judge` after),
:data:`RESEND` (send the current tick and state again), :data:`START` (start the first
episode), :class:`End` (end the episode with this outcome and message), :class:`Refuse`
(count a refused input). It reads no clock of its own.

Where each rule is:

- :func:`classify_stamp`: a command's stamp against the episode (future, not a step of it,
  a past step, the current one); the real-time path's checks use it too.
- :meth:`Lockstep.offer`: thrust and torque are paired by identical stamp t_k; a late
  duplicate of an answered step is dropped.
- :meth:`Lockstep._answered`: no step while foreign publishers are present or within
  ``foreign_grace`` after (:class:`ForeignHold`); none either beyond ``record_window``
  steps ahead of the recorder's acknowledgement (:meth:`Lockstep.record_allows`).
- :meth:`Lockstep.watch`: re-send every ``resend_period``; ``command_timeout`` and
  ``record_timeout``, neither counted while held for foreign publishers nor across a stall
  of the watchdog itself (:meth:`Lockstep._own_stall`); the start and ``startup_timeout``.
- :meth:`Lockstep.judge`: the end of a step: the vehicle's outcome or ``duration``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

FUTURE, OFF_GRID, PAST, CURRENT = "future", "off_grid", "past", "current"

# The outcomes of an episode, as the plant's status names them: the ones this protocol
# decides, and the vehicle's own (quad_sim.plant.Outcome). ENDED is every outcome that ends
# an episode: the launcher, the tuner and the campaign wait for one of these.
RUNNING = "running"
FINISHED = "finished"
COMMAND_TIMEOUT = "command_timeout"
RECORD_TIMEOUT = "record_timeout"
ABORTED = "aborted"
DIVERGED = "diverged"          # a state became NaN or infinite
FLEW_AWAY = "flew_away"        # farther than max_distance from the origin
TUMBLED = "tumbled"            # tilt beyond 90 degrees: upside down
ENDED = (FINISHED, DIVERGED, FLEW_AWAY, TUMBLED, COMMAND_TIMEOUT, ABORTED, RECORD_TIMEOUT)

# The record window a recorder of every step gives the plant (its ``record_window``
# parameter): fly's, and every graph that flies tuning or campaign episodes.
RECORD_WINDOW = 200      # steps the plant may run ahead of the recorder's acknowledgement
COMMANDS = ("thrust", "torque")

# A watchdog call later than this many of its periods means the node itself stood still
# (descheduled, stopped): what arrived meanwhile is still queued, unprocessed.
STALL_PERIODS = 5


def classify_stamp(stamp: int, t_ns: int, start_ns: int, period_ns: int) -> str:
    """A command's stamp against the plant's time t_ns in the episode started at start_ns:
    FUTURE, OFF_GRID (before the episode or not on its step grid), PAST or CURRENT."""
    if stamp > t_ns:
        return FUTURE
    if stamp < start_ns or (stamp - start_ns) % period_ns:
        return OFF_GRID
    return CURRENT if stamp == t_ns else PAST


@dataclass(frozen=True)
class Step:
    stamp: int
    commands: dict


@dataclass(frozen=True)
class End:
    outcome: str
    message: str = ""
    give_up: bool = False        # no episode could start: the node exits (code 3)
    last_state: bool = False     # send the state the step reached first, like any other


@dataclass(frozen=True)
class Refuse:
    reason: str


RESEND = "resend"
START = "start"


@dataclass(frozen=True)
class Settings:
    """The plant's parameters the protocol reads (seconds of wall time, ns of sim time)."""

    period_ns: int
    duration_ns: int = 0                 # 0: no end
    command_timeout: float = 5.0
    resend_period: float = 0.25
    startup_timeout: float = 60.0
    autostart: bool = True
    record_window_ns: int = 0            # 0: no recorder to wait for
    record_timeout: float = 60.0
    foreign_grace: float = 0.5
    watch_period: float = 0.02

    @classmethod
    def from_values(cls, v: dict, watch_period: float = 0.02) -> "Settings":
        period_ns = int(round(v["control_period"] * 1e9))
        return cls(period_ns=period_ns, duration_ns=int(round(v["duration"] * 1e9)),
                   command_timeout=v["command_timeout"], resend_period=v["resend_period"],
                   startup_timeout=v["startup_timeout"], autostart=v["autostart"],
                   record_window_ns=v["record_window"] * period_ns,
                   record_timeout=v["record_timeout"], foreign_grace=v["foreign_grace"],
                   watch_period=watch_period)


@dataclass
class Episode:
    """Everything of one episode; a new episode is a new instance (:meth:`Lockstep.start`).
    Number 0 is the time before the first episode."""

    number: int = 0
    start_ns: int = 0
    t_ns: int = 0
    steps: int = 0
    saturated_steps: int = 0
    resent_ticks: int = 0
    outcome: str = RUNNING
    running: bool = False
    answers: dict = field(default_factory=dict)   # commands stamped t_ns so far
    answered: bool = False       # t_ns is answered (stepped, or held for the recorder)
    wait_since: float = 0.0      # wall time since which the answer for t_ns is awaited
    held: Step | None = None     # answered, waiting for the recorder
    held_since: float = 0.0
    resend_after_hold: bool = False
    foreign_held_s: float = 0.0


class ForeignHold:
    """Publishers on the graph's lockstep topics other than its own, as the node's graph
    queries find them: while there are any, and ``grace`` s after the last has gone, the
    flight is held."""

    def __init__(self):
        self.present: dict = {}       # topic -> node names, now
        self.seen: dict = {}          # topic -> set of node names, ever
        self.gone_at = -math.inf

    def update(self, found: dict, now: float) -> bool:
        """The publishers found now (topic -> node names); True when that changed."""
        for t, names in found.items():
            self.seen.setdefault(t, set()).update(names)
        if found == self.present:
            return False
        if self.present and not found:
            self.gone_at = now
        self.present = dict(found)
        return True

    def holding(self, now: float, grace: float) -> bool:
        return bool(self.present) or now - self.gone_at < grace

    def describe(self) -> str:
        """``/thrust from /backstepping, /intruder; ...`` for the present ones."""
        return "; ".join(f"{t} from {', '.join(n)}" for t, n in self.present.items())


def last_allowed_ns(acked_ns: int, start_ns: int, period_ns: int, window_ns: int) -> int:
    """The stamp of the last step a plant with a record window of ``window_ns`` may reach
    while the recorder's acknowledgement is ``acked_ns`` (-1: none yet) in the episode
    started at ``start_ns`` (:meth:`Lockstep.record_allows`): on the episode's grid."""
    bound = max(acked_ns, start_ns - period_ns) + window_ns
    return start_ns + (bound - start_ns) // period_ns * period_ns


class Lockstep:
    """The protocol's decisions for one plant; :attr:`ep` is the current episode."""

    def __init__(self, settings: Settings, now: float):
        self.cfg = settings
        self.ep = Episode()
        self.foreign = ForeignHold()
        self.acked_ns = -1            # the recorder holds every step up to this stamp
        self.started_at = now         # the node's start (startup_timeout)
        self.last_watch = now
        self.last_send = now

    # -- episodes ------------------------------------------------------------------------
    def next_start_ns(self, announced_ns: int) -> int:
        """Where a new episode starts: /clock stays monotonic across episodes, and no stamp
        of the old one is reused (an ended flight may have announced t_(k+1))."""
        if self.ep.number == 0:
            return self.ep.t_ns
        return max(self.ep.t_ns, announced_ns) + self.cfg.period_ns

    def start(self, t_ns: int, now: float) -> None:
        """A new episode at t_ns; the hold before the first one counts in the first."""
        old = self.ep
        self.ep = Episode(number=old.number + 1, start_ns=t_ns, t_ns=t_ns, running=True,
                          wait_since=now,
                          foreign_held_s=old.foreign_held_s if old.number == 0 else 0.0)
        self.last_send = now

    def end(self, outcome: str, message: str = "", give_up: bool = False,
            last_state: bool = False) -> End:
        self.ep.running = False
        self.ep.outcome = outcome
        self.ep.held = None
        return End(outcome, message or outcome, give_up, last_state)

    def abort(self) -> End | None:
        """A reset: the episode under way (if any) ends as aborted."""
        return self.end(ABORTED, "reset") if self.ep.running else None

    def advance(self) -> int:
        """The step is taken: t_(k+1) is the new time (returned)."""
        ep = self.ep
        ep.t_ns += self.cfg.period_ns
        ep.steps += 1
        ep.answers = {}
        ep.answered = False
        return ep.t_ns

    def judge(self, vehicle_outcome: str) -> End | None:
        """After a step: the vehicle's outcome, else the end of ``duration``, else None.
        Either way the state the step reached is the episode's last record: it goes out
        (a failed flight's record is as complete as a finished one's)."""
        if vehicle_outcome != RUNNING:
            return self.end(vehicle_outcome, last_state=True)
        d = self.cfg.duration_ns
        if d > 0 and self.ep.t_ns - self.ep.start_ns >= d:
            return self.end(FINISHED, last_state=True)
        return None

    def announces(self, t_ns: int) -> bool:
        """Is t_ns a step of the running episode (its episode_time may go out ahead)?"""
        d = self.cfg.duration_ns
        return self.ep.running and not (d > 0 and t_ns - self.ep.start_ns > d)

    def sent(self, now: float) -> None:
        """The state of t_k went out: its answer is awaited from now."""
        self.ep.wait_since = now
        self.last_send = now

    # -- answers and acknowledgements -----------------------------------------------------
    def offer(self, key: str, stamp, value, now: float) -> list:
        """A command (value None: refused for its content, the step is still answered)."""
        ep = self.ep
        if not ep.running or stamp is None:
            return []
        kind = classify_stamp(stamp, ep.t_ns, ep.start_ns, self.cfg.period_ns)
        if kind == FUTURE:
            return [Refuse(f"{key}: stamp from the future")]
        if kind == OFF_GRID:
            return [Refuse(f"{key}: stale stamp (not a step of this episode)")]
        if kind == PAST or ep.answered:
            return []            # a late duplicate of an answered step: not an error
        ep.answers[key] = value
        if len(ep.answers) < len(COMMANDS):
            return []
        ep.answered = True
        return self._answered(Step(stamp, ep.answers), now)

    def _answered(self, step: Step, now: float) -> list:
        ep = self.ep
        if self.foreign.holding(now, self.cfg.foreign_grace):
            # Another node may have refused this step's messages: do not step; the step
            # is sent again once the graph is clean, and answered again for everyone.
            ep.answers = {}
            ep.answered = False
            ep.resend_after_hold = True
            return []
        if not self.record_allows():
            ep.held = step               # stepped when the recorder catches up
            ep.held_since = now
            return []
        return [step]

    def ack(self, stamp: int, now: float) -> list:
        """The recorder holds every lockstep message up to ``stamp``."""
        self.acked_ns = max(self.acked_ns, stamp)
        ep = self.ep
        if not ep.running or ep.held is None or not self.record_allows():
            return []
        step, ep.held = ep.held, None
        return self._answered(step, now)

    def record_allows(self) -> bool:
        """May the plant step from t_k to t_(k+1)? Only while the recorder holds every step
        up to t_(k+1) - record_window: the publishers' replay caches keep more steps than
        the window, so whatever the recorder still misses can be sent again from them."""
        w = self.cfg.record_window_ns
        if not w:
            return True
        return self.ep.t_ns + self.cfg.period_ns <= last_allowed_ns(
            self.acked_ns, self.ep.start_ns, self.cfg.period_ns, w)

    # -- the watchdog --------------------------------------------------------------------
    def watch(self, now: float, ready: bool = False) -> list:
        """Every ``watch_period``; ``ready``: the controllers and subscribers are there."""
        dt = now - self.last_watch
        self.last_watch = now
        self._own_stall(dt)
        if self.ep.number == 0:
            return self._before_start(now, dt, ready)
        if not self.ep.running:
            return []
        return self._while_running(now, dt)

    def _own_stall(self, dt: float) -> None:
        """A watchdog that was itself held up (descheduled, stopped) has not yet seen what
        arrived meanwhile: its own stall is not time spent waiting for anyone."""
        if dt <= STALL_PERIODS * self.cfg.watch_period:
            return
        lost = dt - self.cfg.watch_period
        self.started_at += lost
        self.ep.wait_since += lost
        self.ep.held_since += lost

    def _before_start(self, now: float, dt: float, ready: bool) -> list:
        holding = self.foreign.holding(now, self.cfg.foreign_grace)
        if holding:
            self.ep.foreign_held_s += dt
        if self.cfg.autostart and ready and not holding:
            return [START]
        if now - self.started_at <= self.cfg.startup_timeout:
            return []
        why = ("controllers did not appear within startup_timeout" if self.cfg.autostart
               else "nobody started an episode (~/reset) within startup_timeout")
        if self.foreign.present:
            why += f"; held: foreign publishers on {self.foreign.describe()}"
        self.ep.number = 1
        return [self.end(COMMAND_TIMEOUT, why, give_up=True)]

    def _while_running(self, now: float, dt: float) -> list:
        ep, cfg = self.ep, self.cfg
        out = []
        if self.foreign.holding(now, cfg.foreign_grace):
            # Held, not timed out: the flight goes on unchanged once only the graph is left.
            ep.foreign_held_s += dt
            ep.wait_since = now
            ep.held_since = now
        elif ep.resend_after_hold:
            ep.resend_after_hold = False
            out.append(self._resend(now))
        if ep.held is not None:
            if now - ep.held_since > cfg.record_timeout:
                out.append(self.end(RECORD_TIMEOUT, (
                    f"the recorder acknowledged nothing after t={self.acked_ns * 1e-9:.3f} s "
                    f"within {cfg.record_timeout} s")))
            elif now - self.last_send > cfg.resend_period:
                # The recorder may have refused this step's messages: send it again so it
                # sees where the flight is and asks for the steps it lacks.
                out.append(self._resend(now))
            return out
        # The first step of an episode may also wait for discovery to finish.
        limit = cfg.command_timeout if ep.steps else max(cfg.command_timeout,
                                                          cfg.startup_timeout)
        if now - ep.wait_since > limit:
            missing = [k for k in COMMANDS if k not in ep.answers]
            out.append(self.end(COMMAND_TIMEOUT, (
                f"no {' and '.join(missing)} for t={ep.t_ns * 1e-9:.3f} s within {limit} s")))
        elif now - self.last_send > cfg.resend_period:
            out.append(self._resend(now))
        return out

    def _resend(self, now: float) -> str:
        self.ep.resent_ticks += 1
        self.last_send = now
        return RESEND

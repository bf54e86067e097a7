"""Real-time mode's inputs for one episode (ROS-free): the newest command of each kind,
when each last came, the onboard failsafe's state and the deadline figures."""
from __future__ import annotations

from quad_core.lockstep import COMMANDS, FUTURE, OFF_GRID, classify_stamp
from quad_sim.deadlines import Deadlines


class RealtimeInputs:
    """A new instance per episode; ``now`` is its start (the controllers' grace)."""

    def __init__(self, now: float):
        self.latest = dict.fromkeys(COMMANDS)          # key -> (stamp, value) or None
        self.fresh = dict.fromkeys(COMMANDS, now)      # wall time of the last one taken
        self.ticks = dict.fromkeys(COMMANDS, 0)        # loop ticks since then
        self.deadlines = Deadlines()
        self.failsafe_since = None
        self.failsafe_steps = 0
        self.waiting_steps = 0

    def take(self, key: str, stamp: int, value, now: float, ep, period_ns: int,
             window_s: float) -> str | None:
        """A command answers a state sent in this episode at most ``window_s`` ago and is not
        older than the one held; returns the refusal, or None when it is taken."""
        kind = classify_stamp(stamp, ep.t_ns, ep.start_ns, period_ns)
        if kind == FUTURE:
            return f"{key}: stamp from the future"
        if kind == OFF_GRID or ep.t_ns - stamp > window_s * 1e9:
            return f"{key}: stamp outside the command window"
        held = self.latest[key]
        if held is not None and stamp < held[0]:
            return f"{key}: out-of-order stamp"
        self.latest[key] = (stamp, value)
        self.fresh[key] = now
        self.ticks[key] = 0
        other = self.latest["torque" if key == "thrust" else "thrust"]
        if other is not None and other[0] == stamp:
            self.deadlines.answered(stamp, now)
        return None

    def silent(self, now: float, period: float, timeout: float) -> list:
        """The commands not taken for ``timeout`` s, at a loop tick. Silence is measured on
        two clocks, and both must say so: wall time, and the loop's own ticks. A loop held up
        (descheduled on a loaded machine, or slowed by a flood of foreign messages) has not
        yet handled the commands that came meanwhile, so one late tick is not the
        controllers' silence; and a loop that ticks late every time still reaches the
        failsafe, after ``timeout / period`` of its ticks."""
        self.deadlines.tick(now)
        for k in self.ticks:
            self.ticks[k] += 1
        ticks = timeout / period
        return [k for k, t in self.fresh.items()
                if now - t > timeout and self.ticks[k] > ticks]

    def commands(self):
        """The newest (thrust, torque), or None before both came in this episode."""
        thrust, torque = self.latest["thrust"], self.latest["torque"]
        return None if thrust is None or torque is None else (thrust, torque)

    def command(self, now: float, period: float, timeout: float, failsafe, state,
                t_ns: int):
        """The command to fly for the step from t_ns, and what to say (None, or
        (level, text) when the failsafe takes over or hands back)."""
        silent = self.silent(now, period, timeout)
        cmds = self.commands()
        if silent:
            note = None
            if self.failsafe_since is None:
                self.failsafe_since = now
                note = ("warning", f"failsafe: no {' and '.join(silent)} for {timeout} s; "
                                   f"levelling, then descending")
            self.failsafe_steps += 1
            return failsafe.command(state, now - self.failsafe_since), note
        if cmds is None:
            # A new episode before its first commands: hold level, like the failsafe's hold.
            self.waiting_steps += 1
            return failsafe.command(state, 0.0), None
        note = None
        if self.failsafe_since is not None:
            self.failsafe_since = None
            note = ("info", "controllers are back: normal control resumed")
        thrust, torque = cmds
        self.deadlines.applied(min(thrust[0], torque[0]), t_ns)
        return (thrust[1], *torque[1]), note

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
        self.deadlines = Deadlines()
        self.failsafe_since = None
        self.failsafe_steps = 0
        self.waiting_steps = 0
        self.last_tick = None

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
        other = self.latest["torque" if key == "thrust" else "thrust"]
        if other is not None and other[0] == stamp:
            self.deadlines.answered(stamp, now)
        return None

    def silent(self, now: float, period: float, timeout: float) -> list:
        """The commands not taken for ``timeout`` s, at a loop tick. A loop that was itself
        held up (descheduled on a loaded machine) has not yet handled the commands that
        came meanwhile: its own stall is not the controllers' silence."""
        self.deadlines.tick(now)
        gap = now - self.last_tick if self.last_tick is not None else period
        self.last_tick = now
        if gap > 2.0 * period:
            for k in self.fresh:
                self.fresh[k] += gap - period
        return [k for k, t in self.fresh.items() if now - t > timeout]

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

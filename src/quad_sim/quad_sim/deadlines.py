"""Deadline figures of the real-time loop (ROS-free): how late the commands come."""
from __future__ import annotations

import math


class Deadlines:
    """Real-time mode's deadline figures: command latency (wall time from sending the state
    of t_k to holding both commands stamped t_k), steps flown on an older command than the
    latest state's (late), states never answered (missed), and the loop's own lateness."""

    def __init__(self):
        self.sent_at = {}
        self.latencies = []
        self.late = 0
        self.steps = 0
        self.answered_count = 0
        self.max_tick_gap = 0.0
        self._last_tick = None

    def sent(self, stamp: int, now: float) -> None:
        self.sent_at[stamp] = now
        if len(self.sent_at) > 1000:
            del self.sent_at[next(iter(self.sent_at))]     # the oldest

    def answered(self, stamp: int, now: float) -> None:
        t = self.sent_at.pop(stamp, None)
        if t is not None:
            self.answered_count += 1
            if len(self.latencies) < 1_000_000:
                self.latencies.append(now - t)

    def applied(self, command_stamp: int, state_stamp: int) -> None:
        self.steps += 1
        if command_stamp < state_stamp:
            self.late += 1

    def tick(self, now: float) -> None:
        if self._last_tick is not None:
            self.max_tick_gap = max(self.max_tick_gap, now - self._last_tick)
        self._last_tick = now

    def figures(self, states_sent: int) -> dict:
        lat = sorted(self.latencies)
        q = (lambda f: lat[min(len(lat) - 1, int(f * len(lat)))] * 1e3) if lat else \
            (lambda f: math.nan)
        return {"command_latency_ms_p50": q(0.5), "command_latency_ms_p99": q(0.99),
                "command_latency_ms_max": lat[-1] * 1e3 if lat else math.nan,
                "late_steps": self.late, "missed_states": states_sent - self.answered_count,
                "max_loop_gap_ms": self.max_tick_gap * 1e3}

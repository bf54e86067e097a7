"""Counting a node's refused input and its own faults, logged throttled and published on
/diagnostics."""
from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from quad_core.qos import STEADY


class Refusals:
    """Counts refused inputs by reason, logs them throttled and publishes /diagnostics;
    also the node's own faults (:meth:`fault`, e.g. a solver that did not converge), which
    are counted apart: they are not input.

    The first refusal is reported at once; later ones at most once per ``period`` (wall
    time), and a timer reports the counts that came in since, so none goes unreported."""

    def __init__(self, node, period: float = 2.0, stamp=None):
        """``stamp()``: the builtin_interfaces/Time the reports carry (default: the
        node's clock: simulated time under use_sim_time, quad_core.step_clock)."""
        self.node = node
        self._stamp = stamp or (lambda: node.get_clock().now().to_msg())
        self.counts: dict = {}
        self.faults: dict = {}
        self.period = period
        self._last = -math.inf
        self._unreported = 0
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._timer = node.create_timer(period, self._flush, clock=STEADY)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def refuse(self, reason: str) -> None:
        self.counts[reason] = self.counts.get(reason, 0) + 1
        self._unreported += 1
        if time.monotonic() - self._last >= self.period:
            self._flush(reason)

    def fault(self, reason: str) -> None:
        """One of the node's own faults (reported like a refusal, counted apart)."""
        self.faults[reason] = self.faults.get(reason, 0) + 1
        self._unreported += 1
        if time.monotonic() - self._last >= self.period:
            self._flush(reason)

    def _flush(self, reason: str | None = None) -> None:
        if not self._unreported:
            return
        self._last = time.monotonic()
        what = f"{reason}; " if reason else ""
        faults = f"; faults: {self.faults}" if self.faults else ""
        self.node.get_logger().warning(
            f"refused input or fault: {what}{self._unreported} since the last report; "
            f"{self.total} refused in all: {self.counts}{faults}")
        self._unreported = 0
        self.publish()

    def publish(self, extra: dict | None = None) -> None:
        st = DiagnosticStatus()
        st.name = self.node.get_fully_qualified_name()
        st.hardware_id = "quad"
        st.level = DiagnosticStatus.WARN if self.counts or self.faults else DiagnosticStatus.OK
        parts = [f"{self.total} refused inputs"] if self.counts else []
        if self.faults:
            parts.append(f"{sum(self.faults.values())} faults")
        st.message = ", ".join(parts) or "ok"
        vals = {f"refused: {k}": str(v) for k, v in self.counts.items()}
        vals.update({f"fault: {k}": str(v) for k, v in self.faults.items()})
        vals.update(extra or {})
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self._stamp()
        arr.status = [st]
        self._pub.publish(arr)

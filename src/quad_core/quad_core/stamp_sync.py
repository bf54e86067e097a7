"""Exact-stamp synchronisation of several inputs, ROS-free."""
from __future__ import annotations


class StampSync:
    """Collects messages from several inputs and fires once all have one with the same stamp.

    Like message_filters' ExactTime policy, without the dependency. Stamps are integer
    nanoseconds. An input older than the last fired stamp is stale and returned as such.
    """

    def __init__(self, keys, callback, max_pending: int = 20):
        self.keys = tuple(keys)
        self.callback = callback
        self.max_pending = max_pending
        self.pending: dict = {}
        self.last_fired = -1

    def add(self, key, stamp: int, value) -> str:
        """Returns "fired", "waiting" or "stale"."""
        if stamp <= self.last_fired:
            return "stale"
        slot = self.pending.setdefault(stamp, {})
        slot[key] = value
        if len(slot) == len(self.keys):
            del self.pending[stamp]
            for s in [s for s in self.pending if s < stamp]:
                del self.pending[s]
            self.last_fired = stamp
            self.callback(stamp, slot)
            return "fired"
        if len(self.pending) > self.max_pending:
            del self.pending[min(self.pending)]
        return "waiting"

    def reset(self) -> None:
        self.pending.clear()
        self.last_fired = -1

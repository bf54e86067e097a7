"""A controller's lockstep inputs: guarded subscriptions, decoded and paired by stamp."""
from __future__ import annotations

from quad_core.qos import QOS_LOCKSTEP
from quad_core.replay import ReplayCache
from quad_core.source_guard import guarded_subscription
from quad_core.stamp_sync import StampSync
from quad_core.step_clock import StepClock


class LockstepInputs:
    """A controller's inputs: subscriptions whose messages are converted, paired by stamp
    and handed to ``on_inputs(stamp_ns, values)``.

    ``inputs`` lists (key, message type, topic, decode): the subscriptions are raw and
    decode (a ``quad_core.wire`` decoder) gets the serialized bytes and returns
    (stamp_ns, value, reason), so no message object is built; a refused message is
    counted in ``refusals``. When the plant re-sends a tick this node already answered,
    the last answer is published again (it may have been lost while the graph was still
    connecting). The node's clock is the stamp of the latest step handed on
    (quad_core.step_clock: no /clock subscription).
    """

    def __init__(self, node, refusals, inputs, on_inputs, replay: ReplayCache | None = None):
        self.refusals = refusals
        self.replay = replay
        self.clock = StepClock(node)
        self.sync = StampSync([i[0] for i in inputs], self._step)
        self._on_inputs = on_inputs
        self.last = ()
        for key, msg_type, topic, decode in inputs:
            guarded_subscription(
                node, msg_type, topic, lambda data, k=key, d=decode: self._on(k, d, data),
                QOS_LOCKSTEP, refusals, raw=True)

    def _on(self, key, decode, data: bytes) -> None:
        stamp, value, why = decode(data)
        if why:
            self.refusals.refuse(why)
            return
        if self.sync.add(key, stamp, value) == "stale":
            if stamp == self.sync.last_fired:
                for pub, out in self.last:      # a re-sent tick: answer it again
                    pub.publish(out)
            else:
                self.refusals.refuse(f"{key}: stale or out-of-order stamp")

    def _step(self, stamp: int, values: dict) -> None:
        self.clock.reached(stamp)
        self._on_inputs(stamp, values)

    def publish(self, *pairs) -> None:
        """Publish the answer to the current stamp: (publisher, bytes) pairs (kept for
        replays when the node has a ReplayCache)."""
        self.last = pairs
        if self.replay is not None:
            stamp = self.sync.last_fired
            for pub, out in pairs:
                self.replay.publish(pub, stamp, out)
        else:
            for pub, out in pairs:
                pub.publish(out)

    def reset(self) -> None:
        self.sync.reset()
        self.last = ()

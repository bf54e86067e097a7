"""Taking a lockstep topic's messages only from the graph's own publisher."""
from __future__ import annotations

import time


class SourceGuard:
    """Accepts a topic's messages only while the graph's own publisher is its only one.

    Every lockstep topic has exactly one publisher in a graph (the plant, the trajectory or
    a controller). rclpy 7.1 hands a callback no publisher GID per message, so a message is
    attributed by the subscription's matched-publisher events instead: the EventsExecutor
    runs a subscription's events and messages in the order they happened, so a second
    publisher's "matched" event comes before its first message, and its "unmatched" event
    after its last. While a topic has more (or fewer) than one publisher, every message on
    it is refused ("foreign publisher"): neither the intruder's nor the graph's own
    messages are taken, so the flight holds instead of flying someone else's values (the
    lockstep plant re-sends its tick until the topic is clean again; see plant_node).

    ``expected``: the fully qualified name of the node that publishes the topic in this
    graph (quad_core.contract.publishers), when the subscriber knows it: a lone publisher
    of another name (the graph's own one dropped from discovery on a starved machine, a
    foreign node left alone on the topic) is refused too. This is not authentication: a
    node of the expected name that replaces the graph's publisher is taken like a
    restarted one. SROS2 is what authenticates (docs/faults.md)."""

    def __init__(self, node, topic: str, refusals=None, expected: str | None = None):
        self.node = node
        self.topic = topic
        self.refusals = refusals
        self.expected = expected
        self.publishers = None        # matched publishers, from the events (None: not yet)
        self.in_graph = None          # publishers the graph knows, at the latest look
        self.strangers = False        # a publisher the graph knows is not ``expected``
        self._graph_checked = 0.0
        self.refused = 0
        self.sub = None

    def event_callbacks(self):
        from rclpy.event_handler import SubscriptionEventCallbacks
        return SubscriptionEventCallbacks(matched=self._on_matched)

    def attach(self, sub) -> None:
        self.sub = sub
        self._look()

    def _look(self) -> None:
        """The graph's publishers now: their count, and whether one is not ``expected``."""
        name = self.sub.topic_name if self.sub else self.topic
        try:
            if self.expected is None:
                self.in_graph, self.strangers = self.node.count_publishers(name), False
                return
            nodes = self._names(self.node.get_publishers_info_by_topic(name))
        except Exception:            # noqa: BLE001 (a graph query must not end a callback)
            self.in_graph, self.strangers = None, False
            return
        self.in_graph = len(nodes)
        self.strangers = any(n != self.expected for n in nodes)

    @staticmethod
    def _names(infos) -> list:
        return [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos]

    def _on_matched(self, info) -> None:
        before = self.publishers
        self.publishers = info.current_count
        # A new subscription on a topic that already has two publishers may match one of
        # them first: the graph's own count says there are two.
        self._look()
        if max(self.publishers, self.in_graph or 0) > 1 and (before or 0) <= 1:
            self.node.get_logger().warning(
                f"{self.sub.topic_name if self.sub else self.topic}: {self.publishers} "
                f"publishers ({', '.join(self.publisher_nodes()) or 'names not known yet'}); "
                f"refusing its messages until only the graph's own is left")
        elif self.publishers == 1 and (before or 0) > 1:
            self.node.get_logger().info(
                f"{self.sub.topic_name if self.sub else self.topic}: one publisher again; "
                f"its messages are taken")

    def publisher_nodes(self) -> list:
        name = self.sub.topic_name if self.sub is not None else self.topic
        try:
            return self._names(self.node.get_publishers_info_by_topic(name))
        except Exception:            # noqa: BLE001 (a graph query must not end a callback)
            return []

    def ok(self) -> bool:
        """True when a message handled now comes from the topic's only publisher.

        Both counts must say one: the events' (in order with the messages, so a message
        of a publisher that has left since is still refused) and the middleware's current
        one (a new publisher's first message can be handed over a few microseconds before
        its "matched" event is queued; its count is updated by then)."""
        live = self.sub.get_publisher_count() if self.sub is not None else 1
        n = live if self.publishers is None else self.publishers
        if n == 1 and live == 1:
            if self._graph_says_one():
                return True
            # The graph may lag the events (a publisher that has left, or the graph's own
            # one back after a lapse): look again, at most every 10 ms.
            now = time.monotonic()
            if now - self._graph_checked > 0.01:
                self._graph_checked = now
                self._look()
                if self._graph_says_one():
                    return True
        self.refused += 1
        if self.refusals is not None:
            why = (f"{n} publishers" if n != 1 or not self.strangers
                   else f"not {self.expected}")
            self.refusals.refuse(f"{self.topic}: foreign publisher ({why})")
        return False

    def _graph_says_one(self) -> bool:
        return self.in_graph in (None, 1) and not self.strangers


def guarded_subscription(node, msg_type, topic, callback, qos, refusals=None, raw=False,
                         expected: str | None = None):
    """A subscription whose callback only sees messages from the topic's only publisher
    (SourceGuard; ``expected``: that publisher's fully qualified node name, when known);
    returns (subscription, guard)."""
    guard = SourceGuard(node, topic, refusals, expected)

    def cb(msg):
        if guard.ok():
            callback(msg)
    sub = node.create_subscription(msg_type, topic, cb, qos, raw=raw,
                                   event_callbacks=guard.event_callbacks())
    guard.attach(sub)
    return sub, guard

"""Fixtures: a stand-in for an rclpy node (``node``), for unit tests of the pieces nodes are
made of (quad_core.source_guard, replay, lockstep_inputs, refusals) without DDS: it records
what a node would create and lets a test play the graph (publisher counts, incoming
messages, matched events, timers); and a monotonic clock the test sets (``clock``)."""
from __future__ import annotations

from types import SimpleNamespace

import pytest


def qualified(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


class FakeLogger:
    def __init__(self):
        self.lines = []       # (level, message)

    def warning(self, msg):
        self.lines.append(("warning", msg))

    def info(self, msg):
        self.lines.append(("info", msg))


class FakePublisher:
    def __init__(self, msg_type, topic):
        self.msg_type = msg_type
        self.topic_name = qualified(topic)
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg)


class FakeSubscription:
    def __init__(self, node, msg_type, topic, callback, raw, event_callbacks):
        self.node = node
        self.msg_type = msg_type
        self.topic_name = qualified(topic)
        self.callback = callback
        self.raw = raw
        self.event_callbacks = event_callbacks
        self.live = None        # the middleware's matched count, when it differs from graph

    def get_publisher_count(self) -> int:
        """The middleware's count of matched publishers (by default the graph's)."""
        if self.live is not None:
            return self.live
        return len(self.node.graph.get(self.topic_name, []))

    def matched(self, count: int) -> None:
        """The subscription's matched-publisher event, with ``count`` publishers now."""
        self.event_callbacks.matched(SimpleNamespace(current_count=count))


class FakeRosClock:
    """A node's ROS clock: the time a StepClock set last (ns), None before."""

    def __init__(self):
        self.ns = None

    def set_ros_time_override(self, time) -> None:
        self.ns = time.nanoseconds


class FakeNode:
    def __init__(self):
        self.graph: dict = {}          # fully qualified topic -> [publishing node names]
        self.publishers, self.subscriptions, self.timers = [], [], []
        self.logger = FakeLogger()
        self.clock = FakeRosClock()
        self.post_set_callbacks = []

    # -- what a node creates ------------------------------------------------------------
    def create_publisher(self, msg_type, topic, qos):
        pub = FakePublisher(msg_type, topic)
        self.publishers.append(pub)
        return pub

    def create_subscription(self, msg_type, topic, callback, qos, raw=False,
                            event_callbacks=None):
        sub = FakeSubscription(self, msg_type, topic, callback, raw, event_callbacks)
        self.subscriptions.append(sub)
        return sub

    def create_timer(self, period, callback, clock=None):
        self.timers.append((period, callback))
        return callback

    def destroy_subscription(self, sub) -> bool:
        self.subscriptions.remove(sub)
        return True

    def add_post_set_parameters_callback(self, callback) -> None:
        self.post_set_callbacks.append(callback)

    # -- what a node asks the graph -----------------------------------------------------
    def get_logger(self):
        return self.logger

    def get_fully_qualified_name(self) -> str:
        return "/fake"

    def get_clock(self):
        return self.clock

    def resolve_topic_name(self, topic: str) -> str:
        return qualified(topic)

    def count_publishers(self, topic: str) -> int:
        return len(self.graph.get(qualified(topic), []))

    def get_publishers_info_by_topic(self, topic: str) -> list:
        return [SimpleNamespace(node_namespace="/", node_name=n)
                for n in self.graph.get(qualified(topic), [])]

    # -- for the test -------------------------------------------------------------------
    def subscription(self, topic: str) -> FakeSubscription:
        return next(s for s in self.subscriptions if s.topic_name == qualified(topic))

    def publisher(self, topic: str) -> FakePublisher:
        return next(p for p in self.publishers if p.topic_name == qualified(topic))


class FakeClock:
    """``time.monotonic`` under the test's control."""

    def __init__(self, t: float = 100.0):
        self.t = t

    def monotonic(self) -> float:
        return self.t


@pytest.fixture
def node():
    return FakeNode()


@pytest.fixture
def clock(monkeypatch):
    """The wall clock of the modules that throttle or re-check on time.monotonic."""
    from quad_core import refusals, source_guard
    c = FakeClock()
    for mod in (refusals, source_guard):
        monkeypatch.setattr(mod, "time", c)
    return c

"""Re-sending a node's lockstep messages to a recorder that lost or refused a step."""
from __future__ import annotations

from quad_core.qos import QOS_LOCKSTEP, QOS_LOCKSTEP_PUB


def replay_topic(name: str) -> str:
    """Where a publisher re-sends old messages of fully qualified ``name`` for recorders:
    ``/ns/state`` -> ``/ns/replay/state``, ``/clock`` -> ``/replay/clock``."""
    head, _, tail = name.rpartition("/")
    return f"{head}/replay/{tail}"


REPLAY_REQUEST_TOPIC = "record_replay"


class ReplayCache:
    """The last ``depth`` messages a node published on each of its lockstep topics, by
    stamp, sent again on ``replay/<topic>`` when a recorder asks on ``record_replay``
    (std_msgs/String ``"<fully qualified topic> <from ns> <to ns>"``).

    A recorder that lost or refused a step (a loaded machine, a foreign publisher on the
    topic) gets the graph's own bytes back, identical, on a topic of their own: the nodes'
    inputs never see a replay. The plant never runs more than ``record_window`` steps
    ahead of the recorder, fewer than ``depth``, so every step can still be replayed."""

    def __init__(self, node, depth: int = 1000):
        from std_msgs.msg import String
        self.node = node
        self.depth = depth
        self.cache: dict = {}          # fully qualified topic -> {stamp: bytes}, oldest first
        self.replay_pubs: dict = {}
        self._by_pub: dict = {}        # publisher -> its topic's cache (no name lookup per step)
        node.create_subscription(String, REPLAY_REQUEST_TOPIC, self._on_request, QOS_LOCKSTEP)

    def add(self, pub):
        """Keep what ``pub`` publishes through :meth:`publish`; returns ``pub``."""
        name = pub.topic_name
        self.cache[name] = self._by_pub[pub] = {}
        self.replay_pubs[name] = self.node.create_publisher(pub.msg_type, replay_topic(name),
                                                            QOS_LOCKSTEP_PUB)
        return pub

    def publish(self, pub, stamp: int, data: bytes) -> None:
        pub.publish(data)
        c = self._by_pub[pub]
        c[stamp] = data
        if len(c) > self.depth:
            del c[next(iter(c))]

    def _on_request(self, msg) -> None:
        try:
            topic, lo, hi = msg.data.split()
            lo, hi = int(lo), int(hi)
        except ValueError:
            return
        c = self.cache.get(topic)
        if c is None:
            return
        pub = self.replay_pubs[topic]
        for stamp, data in list(c.items()):
            if lo <= stamp <= hi:
                pub.publish(data)

"""A pass-through lockstep participant: the node ``relay`` sends each step's ``reference``
again on ``reference_relayed`` (the same bytes, so the same stamp), and answers the
recorder's replay requests for it (quad_core.replay.ReplayCache).

    PYTHONPATH=tools/relay_participant:$PYTHONPATH python relay.py [--lose-first N]

``--lose-first N``: the first N references are not relayed, as if they had been lost.

Its topic is declared in ``relay_participant/relay_topics.py`` through the entry point
group quad_core.participants; nothing of the stack names it. It creates its publisher only
once its subscription has matched the reference's publisher (the launcher waits for the
relay's topic before the first tick). A step it never got (its reader matched late, a
message lost) is asked for in turn: a recorder's request for ``reference_relayed`` steps is
passed on for ``reference``, and what comes back on ``replay/reference`` goes out on
``replay/reference_relayed`` and into the cache. SIGINT ends it (exit 0)."""
from __future__ import annotations

import sys

from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_core import wire as W
from quad_core.node_tools import run
from quad_core.qos import QOS_LOCKSTEP, QOS_LOCKSTEP_PUB
from quad_core.refusals import Refusals
from quad_core.replay import REPLAY_REQUEST_TOPIC, ReplayCache, replay_topic
from quad_core.source_guard import guarded_subscription

IN, OUT = "reference", "reference_relayed"
MATCH_CHECK_PERIOD = 0.05     # s (wall) between looks at the subscription's match
QOS_REPLAYS = QoSProfile(depth=2000)     # a replay may bring a whole record window at once


class Relay(Node):
    def __init__(self, lose_first: int = 0):
        super().__init__("relay")
        self.lose_first = lose_first
        self.refusals = Refusals(self)
        self.replay = ReplayCache(self)
        self.pub = None
        self.relayed = 0
        self.sub, _ = guarded_subscription(self, MultiDOFJointTrajectory, IN, self._on_reference,
                                           QOS_LOCKSTEP, self.refusals, raw=True)
        self.in_name = self.resolve_topic_name(IN)
        self.out_name = self.resolve_topic_name(OUT)
        # The steps it lacks, from the reference's publisher (quad_core.replay.ReplayCache).
        self.ask_upstream = self.create_publisher(String, REPLAY_REQUEST_TOPIC, QOS_LOCKSTEP)
        self.create_subscription(String, REPLAY_REQUEST_TOPIC, self._on_request, QOS_LOCKSTEP)
        guarded_subscription(self, MultiDOFJointTrajectory, replay_topic(self.in_name),
                             self._on_replayed, QOS_REPLAYS, self.refusals, raw=True)
        self._timer = self.create_timer(MATCH_CHECK_PERIOD, self._when_matched)

    def _when_matched(self) -> None:
        if self.sub.get_publisher_count() < 1:
            return
        self._timer.cancel()
        self.pub = self.replay.add(self.create_publisher(MultiDOFJointTrajectory, OUT,
                                                         QOS_LOCKSTEP_PUB))
        self.get_logger().info(f"relaying {IN} to {OUT}")

    def _on_request(self, msg) -> None:
        """A recorder asks for steps of the relayed topic: the ones this relay holds go out
        from its ReplayCache; the request is passed on for the reference, whose replies
        fill in the ones it lacks (:meth:`_on_replayed`)."""
        topic, _, steps = msg.data.partition(" ")
        if topic == self.out_name and self.pub is not None:
            self.ask_upstream.publish(String(data=f"{self.in_name} {steps}"))

    def _on_replayed(self, data: bytes) -> None:
        stamp, ref, _ = W.decode_reference(data)
        if ref is None or self.pub is None:
            return
        cache = self.replay.cache[self.out_name]
        if stamp not in cache:
            cache[stamp] = bytes(data)
            self.replay.replay_pubs[self.out_name].publish(bytes(data))

    def _on_reference(self, data: bytes) -> None:
        stamp, ref, why = W.decode_reference(data)
        if ref is None:
            self.refusals.refuse(why)
            return
        if self.pub is None:
            return
        if self.lose_first > 0:
            self.lose_first -= 1
            return
        self.replay.publish(self.pub, stamp, bytes(data))
        self.relayed += 1


def main() -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="relay")
    ap.add_argument("--lose-first", type=int, default=0)
    a, ros_args = ap.parse_known_args()
    return run(lambda: Relay(a.lose_first), ros_args)


if __name__ == "__main__":
    sys.exit(main())

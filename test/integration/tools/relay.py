"""A pass-through lockstep participant: the node ``relay`` sends each step's ``reference``
again on ``reference_relayed`` (the same bytes, so the same stamp), and answers the
recorder's replay requests for it (quad_core.node_tools.ReplayCache).

    PYTHONPATH=tools/relay_participant:$PYTHONPATH python relay.py

Its topic is declared in ``relay_participant/relay_topics.py`` through the entry point
group quad_core.participants; nothing of the stack names it. It creates its publisher only
once its subscription has matched the reference's publisher, so a recorder that sees the
relay's topic (the launcher waits for that before the first tick) sees a relay that gets
every step. SIGINT ends it (exit 0)."""
from __future__ import annotations

import sys

from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_core import wire as W
from quad_core.node_tools import (QOS_LOCKSTEP, QOS_LOCKSTEP_PUB, Refusals, ReplayCache,
                                  guarded_subscription, run)

IN, OUT = "reference", "reference_relayed"
MATCH_CHECK_PERIOD = 0.05     # s (wall) between looks at the subscription's match


class Relay(Node):
    def __init__(self):
        super().__init__("relay")
        self.refusals = Refusals(self)
        self.replay = ReplayCache(self)
        self.pub = None
        self.relayed = 0
        self.sub, _ = guarded_subscription(self, MultiDOFJointTrajectory, IN, self._on_reference,
                                           QOS_LOCKSTEP, self.refusals, raw=True)
        self._timer = self.create_timer(MATCH_CHECK_PERIOD, self._when_matched)

    def _when_matched(self) -> None:
        if self.sub.get_publisher_count() < 1:
            return
        self._timer.cancel()
        self.pub = self.replay.add(self.create_publisher(MultiDOFJointTrajectory, OUT,
                                                         QOS_LOCKSTEP_PUB))
        self.get_logger().info(f"relaying {IN} to {OUT}")

    def _on_reference(self, data: bytes) -> None:
        stamp, ref, why = W.decode_reference(data)
        if ref is None:
            self.refusals.refuse(why)
            return
        if self.pub is not None:
            self.replay.publish(self.pub, stamp, bytes(data))
            self.relayed += 1


if __name__ == "__main__":
    sys.exit(run(Relay))

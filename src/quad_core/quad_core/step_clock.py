"""A lockstep node's ROS clock, set from the steps it receives instead of from /clock.

Under ``use_sim_time`` rclpy's TimeSource subscribes every node to /clock and moves the
node's clock with each message: in lockstep that is one more delivery per step and node
(a DDS hand-over, an executor wake-up, a Clock message built, a callback), which the
controllers and the reference would take only to stamp their /diagnostics and parameter
events. Their steps already carry that time: every lockstep message of step k is stamped
t_k, the same t_k the plant's /clock of that step holds. :class:`StepClock` moves the
node's clock to each step's stamp as the node takes it and removes the TimeSource's /clock
subscription, so the node keeps ROS's convention (``use_sim_time`` true, its clock reads
simulated time, ``ros2 param get /<node> use_sim_time`` says so) without the delivery.
The plant still publishes /clock for everyone else (RViz, ros2 bag, the recorder).

The node's clock is then the stamp of the latest step it took, never going back (a
re-sent or replayed step does not move it; the reference's tick of t_(k+1) may come
before the plant's /clock of t_k would have). ``use_sim_time`` false: the node's clock is
the system clock, as ever (the stamps are set, and ignored, as rclpy does). Setting
``use_sim_time`` at run time makes rclpy subscribe again; the subscription is removed once
the change is done.

``QUAD_CLOCK=topic`` leaves rclpy's TimeSource as it is (the /clock subscription, the clock
moved by it): what ``./quad bench`` compares against.
"""
from __future__ import annotations

import os

from rclpy.clock_type import ClockType
from rclpy.time import Time

CLOCK_TOPIC = "/clock"       # rclpy.time_source.CLOCK_TOPIC (remapped in a namespace)
STEPS, TOPIC = "steps", "topic"


def mode() -> str:
    """STEPS (the default) or TOPIC, from QUAD_CLOCK; ValueError for anything else."""
    m = os.environ.get("QUAD_CLOCK", STEPS)
    if m not in (STEPS, TOPIC):
        raise ValueError(f"QUAD_CLOCK={m!r}: {STEPS} or {TOPIC}")
    return m


class StepClock:
    """Moves ``node``'s clock to the stamps of the steps it takes (:meth:`reached`)."""

    def __init__(self, node):
        self.node = node
        self.ns = -1
        self.active = mode() == STEPS
        if self.active:
            self._drop_clock_subscription()
            node.add_post_set_parameters_callback(self._after_set)

    def reached(self, stamp_ns: int) -> None:
        """The node takes the step stamped ``stamp_ns``: its clock reads it from now on
        (unless it already reads a later one)."""
        if stamp_ns > self.ns and self.active:
            self.ns = stamp_ns
            self.node.get_clock().set_ros_time_override(
                Time(nanoseconds=stamp_ns, clock_type=ClockType.ROS_TIME))

    def clock_subscriptions(self) -> list:
        """The node's subscriptions to its clock topic (rclpy's TimeSource's)."""
        topic = self.node.resolve_topic_name(CLOCK_TOPIC)
        return [s for s in self.node.subscriptions if s.topic_name == topic]

    def _drop_clock_subscription(self) -> None:
        for sub in self.clock_subscriptions():
            self.node.destroy_subscription(sub)

    def _after_set(self, parameters) -> None:
        if any(p.name == "use_sim_time" for p in parameters):
            self._drop_clock_subscription()

"""Records what crosses the graph: the flight table, and every topic into an MCAP file.

FlightRecorder: attach to any node; it subscribes to the stack's topics (relative names, so
the node's namespace applies), files every message under its stamp and joins them into rows
(quad_sim.flight_table). The launcher uses it for the run folder, the GA tuner to score
episodes.

GraphRecorder: the thin rclpy part of ``flight.mcap`` (quad_sim.bag writes the file). It
discovers the graph's topics, subscribes to each with rclpy's raw subscriptions (the CDR
bytes, never decoded) and a QoS adapted to the publishers' offers, as ``ros2 bag record``
does: transient local when every publisher is (so latched topics are captured), reliable
when every publisher is.
"""
from __future__ import annotations

import importlib
import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState, TimeReference
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_sim import bag
from quad_sim.flight_table import FlightTable
from quad_sim.metrics import COLUMNS
from quad_sim.node_tools import QOS_LATCHED, QoSProfile
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

# Deep reliable queues: the recorder is off the lockstep path and may lag behind it.
QOS_RECORD = QoSProfile(depth=2000, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class FlightRecorder(FlightTable):
    """``subscribe=False``: no subscriptions of its own but ``status``; whoever already
    takes the topics raw (the launcher's GraphRecorder) hands each message to
    ``tap(topic)``'s handler, so a recorded flight is delivered to the launcher once, not
    twice (each delivery costs the 2-core machine two thread wake-ups)."""

    TOPICS = ((Odometry, "state"), (Odometry, "ground_truth"),
              (MultiDOFJointTrajectory, "reference"), (QuaternionStamped, "attitude_setpoint"),
              (WrenchStamped, "thrust"), (WrenchStamped, "torque"),
              (JointState, "rotor_speeds"), (TimeReference, "episode_time"))

    def __init__(self, node, prefix: str = "", subscribe: bool = True):
        super().__init__()
        self.node = node
        p = prefix
        self.subs = {}
        # Fully qualified name -> raw handler (the node's namespace and remappings apply).
        self.taps = {node.resolve_topic_name(p + t): self.raw_handler(t) for _, t in self.TOPICS}

        def sub(msg_type, topic, qos):
            # Raw: the serialized bytes, read by quad_sim.wire (same values as the message
            # objects; at 10x real time those cost the recorder more than a core).
            cb = self.raw_handler(topic)
            self.subs[p + topic] = node.create_subscription(
                msg_type, p + topic, cb or self.handler(topic), qos, raw=cb is not None)
        if subscribe:
            for msg_type, topic in self.TOPICS:
                sub(msg_type, topic, QOS_RECORD)
        sub(DiagnosticStatus, "status", QOS_LATCHED)

    def tap(self, topic: str):
        """The raw handler for a fully qualified topic name, or None if not a stack topic."""
        return self.taps.get(topic)

    def connected(self) -> bool:
        """True once every lockstep topic has a matched publisher (ground_truth is
        optional): from then on nothing of a flight is lost. Without subscriptions of its
        own only ``status`` is checked here (the tapped recorder says the rest)."""
        return all(s.get_publisher_count() > 0 for t, s in self.subs.items()
                   if not t.endswith("ground_truth"))


def write_csv(path, table: np.ndarray) -> None:
    np.savetxt(path, table, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.9g")


def read_csv(path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


# -- every topic into flight.mcap -------------------------------------------------------
def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type`` (ImportError / AttributeError / ValueError)."""
    pkg, ns, name = bag.split_type(type_name)
    return getattr(importlib.import_module(f"{pkg}.{ns}"), name)


def _policy(value) -> str:
    return getattr(value, "name", str(value)).lower()


def offered_qos(profile) -> dict:
    """rclpy QoSProfile -> the dict quad_sim.bag.qos_yaml takes."""
    return {"history": _policy(profile.history), "depth": profile.depth,
            "reliability": _policy(profile.reliability),
            "durability": _policy(profile.durability), "liveliness": _policy(profile.liveliness),
            "deadline": profile.deadline.nanoseconds, "lifespan": profile.lifespan.nanoseconds,
            "liveliness_lease_duration": profile.liveliness_lease_duration.nanoseconds,
            "avoid_ros_namespace_conventions": profile.avoid_ros_namespace_conventions}


def request_qos(profiles) -> QoSProfile:
    """What to subscribe with to get every publisher's messages, latched ones included."""
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


class GraphRecorder:
    """Records every topic the graph has (discovered every ``period`` s) into ``path``."""

    def __init__(self, node, path, namespace: str = "", period: float = 0.1, taps=None):
        """``taps(topic)``: a callable also given each message of ``topic``, or None."""
        self.node = node
        self.taps = taps or (lambda topic: None)
        self.namespace = namespace
        self.bag = bag.BagWriter(path, namespace)
        self.lock = threading.Lock()
        self.subs: dict = {}
        self.skipped: dict = {}      # topic -> why it is not recorded
        self.lockstep = [bag.resolve(t, namespace) for t in bag.LOCKSTEP_TOPICS]
        self.timer = node.create_timer(period, self.discover)
        self.discover()

    def _log(self, text: str) -> None:
        self.node.get_logger().warning(f"flight.mcap: {text}")

    def discover(self) -> None:
        if self.bag.closed:
            return
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subs or topic in self.skipped:
                continue
            pubs = self.node.get_publishers_info_by_topic(topic)
            if not pubs:
                continue             # subscribers only so far: the QoS to ask is not known
            if len(types) != 1:
                self.skipped[topic] = f"several types {types}: not recorded"
                self._log(f"{topic}: {self.skipped[topic]}")
                continue
            try:
                cls = message_class(types[0])
            except (ImportError, AttributeError, ValueError) as e:
                self.skipped[topic] = f"type {types[0]} not found ({e}): not recorded"
                self._log(f"{topic}: {self.skipped[topic]}")
                continue
            profiles = [p.qos_profile for p in pubs]
            hashes = {str(p.topic_type_hash) for p in pubs if getattr(p, "topic_type_hash", "")}
            with self.lock:
                why = self.bag.add_topic(topic, types[0],
                                         bag.qos_yaml([offered_qos(q) for q in profiles]),
                                         hashes.pop() if len(hashes) == 1 else "")
            if why:
                self._log(f"no message definition, recorded without: {why}")
            self.subs[topic] = self.node.create_subscription(
                cls, topic, self._writer(topic, self.taps(topic)), request_qos(profiles),
                raw=True)

    def _writer(self, topic: str, also):
        def write(data: bytes) -> None:
            with self.lock:
                if not self.bag.closed:
                    self.bag.write(topic, data)
            if also is not None:
                also(data)
        return write

    def missing(self) -> list:
        """Lockstep topics not yet subscribed and matched (a topic that cannot be recorded
        is not waited for). Empty: a flight started now is recorded from its first tick
        (the other topics are latched or not published per step)."""
        subs = dict(self.subs)
        return [t for t in self.lockstep if t not in self.skipped
                and not (t in subs and subs[t].get_publisher_count() > 0)]

    def ready(self) -> bool:
        return not self.missing()

    def complete(self, ns: int) -> bool:
        """True once the recorded lockstep topics (but status) have their message stamped
        ``ns``."""
        subs = dict(self.subs)
        with self.lock:
            return all(self.bag.has(t, ns) for t in self.lockstep
                       if t in subs and not t.endswith("status"))

    def close(self) -> dict:
        """Stop recording and finish the file (call when the node no longer spins)."""
        self.timer.cancel()
        with self.lock:
            info = self.bag.close()
        info["mcap_skipped_topics"] = dict(self.skipped)
        return info

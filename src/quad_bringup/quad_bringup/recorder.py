"""Records what crosses the graph: the flight table, and every topic into an MCAP file.

FlightRecorder: attach to any node; it subscribes to the stack's topics (relative names, so
the node's namespace applies), files every message under its stamp and joins them into rows
(quad_bringup.flight_table). The launcher uses it for the run folder, the GA tuner to score
episodes.

GraphRecorder: the thin rclpy part of ``flight.mcap`` (quad_bringup.bag writes the file). It
discovers the graph's topics, subscribes to each with rclpy's raw subscriptions (the CDR
bytes, never decoded) and a QoS adapted to the publishers' offers, as ``ros2 bag record``
does: transient local when every publisher is (so latched topics are captured), reliable
when every publisher is.

Both take a lockstep topic only from the graph's own publisher
(quad_core.source_guard.SourceGuard) and only as a valid message. Whichever of them
subscribes to the lockstep topics keeps every step the one way (quad_bringup.steps.StepKeeper)
and asks for the steps it misses again (record_replay, quad_core.replay.ReplayCache);
quad_bringup.recording.Recording puts them together for ``fly``. RecordAck tells the plant
how far the record is complete.
"""
from __future__ import annotations

import importlib
import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus

from quad_bringup import bag
from quad_core import wire as W
from quad_bringup.flight_table import EPISODE, KEY_TOPIC, TOPICS as TABLE_TOPICS, FlightTable
from quad_core import messages as M
from quad_core.contract import TABLE as TABLE_KEY, publishers as contract_publishers
from quad_bringup import metrics
from quad_bringup.steps import StepKeeper
from quad_bringup.metrics import COLUMNS
from quad_core.qos import QOS_LATCHED_READER, QOS_LOCKSTEP
from quad_core.replay import REPLAY_REQUEST_TOPIC, replay_topic
from quad_core.source_guard import SourceGuard, guarded_subscription
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Deep reliable volatile queues (for the graph's topics and their replays alike): the
# recorder is off the lockstep path and may lag behind it.
QOS_RECORD = QoSProfile(depth=2000)


class FlightRecorder(FlightTable):
    """``subscribe=False``: no subscriptions of its own but ``status``; whoever already
    takes the topics raw (the launcher's GraphRecorder) hands each message to
    ``tap(topic)``'s handler, so a recorded flight is delivered to the launcher once, not
    twice (each delivery costs the 2-core machine two thread wake-ups).

    With its own subscriptions and ``period_ns``, it keeps every step of the lockstep
    topics in ``keeper`` (quad_bringup.steps.StepKeeper), as the MCAP recorder does.

    ``keys``: the table keys it subscribes to (default all; the episode's tick and
    ``status`` always): a scorer that reads a few columns takes no delivery of the others,
    each of which costs the publishing process a hand-over per step."""

    # The topics of the table (the plant's clock aside), as quad_core.contract types them.
    TOPICS = tuple((M.message_type(t), t) for t in TABLE_TOPICS)

    def __init__(self, node, prefix: str = "", subscribe: bool = True, period_ns: int = 0,
                 keys=None):
        super().__init__(keys)
        topics = self.TOPICS if keys is None else tuple(
            (m, t) for m, t in self.TOPICS if TABLE_KEY[t] in (*keys, EPISODE))
        from std_msgs.msg import String
        self.node = node
        p = self.prefix = prefix
        self.subs = {}
        # Fully qualified name -> raw handler (the node's namespace and remappings apply).
        self.taps = {node.resolve_topic_name(p + t): self.handler(t) for _, t in topics}
        self.guards = {}
        self.keeper = StepKeeper(period_ns, self.lockstep_keys) if subscribe and period_ns \
            else None
        if self.keeper is not None:
            for key in self.lockstep_keys:
                self.keeper.track(key)
            self.on_filed, self.on_started = self.keeper.file, self.keeper.start

        def sub(msg_type, topic, qos):
            # Raw: the serialized bytes, read by quad_core.wire (same values as the message
            # objects; at 10x real time those cost the recorder more than a core). Only
            # the graph's own publisher of each topic is taken (quad_core.source_guard.SourceGuard).
            raw = topic != "status"
            self.subs[p + topic], self.guards[p + topic] = guarded_subscription(
                node, msg_type, p + topic, self.handler(topic), qos, raw=raw)
        if subscribe:
            for msg_type, topic in topics:
                sub(msg_type, topic, QOS_RECORD)
                # The steps it missed come back on replay/<topic> when asked (repair()).
                name = replay_topic(node.resolve_topic_name(p + topic))
                self.subs[name], self.guards[name] = guarded_subscription(
                    node, msg_type, name, self.handler(topic), QOS_RECORD, raw=True)
        # In the graph's namespace (a probe outside it records ``prefix``'s graph); a
        # tapped recorder asks nothing (its MCAP recorder does).
        self._req = node.create_publisher(String, p + REPLAY_REQUEST_TOPIC, QOS_LOCKSTEP) \
            if subscribe else None
        sub(DiagnosticStatus, "status", QOS_LATCHED_READER)

    def repair(self, start_ns: int, end_ns: int, period_ns: int) -> dict:
        """Ask the publishers to send again the steps start..end that are missing (a
        message refused while a topic had a second publisher, or lost); returns what is
        missing now."""
        gaps = self.missing(start_ns, end_ns, period_ns)
        for key, stamps in gaps.items():
            self.ask(key, stamps[0], stamps[-1])
        return gaps

    def ask(self, key: str, first_ns: int, last_ns: int) -> None:
        """Request the steps first..last of the table key's topic again."""
        if self._req is not None:
            from std_msgs.msg import String
            topic = self.node.resolve_topic_name(self.prefix + KEY_TOPIC[key])
            self._req.publish(String(data=f"{topic} {first_ns} {last_ns}"))

    def may_ask(self, key: str) -> bool:
        """Whether the key's topic has the graph's own publisher alone again."""
        g = self.guards.get(self.prefix + KEY_TOPIC[key])
        return g is None or g.publishers in (None, 1)

    def refused(self) -> dict:
        """Messages refused on this recorder's own subscriptions: topic -> count."""
        return {t: g.refused for t, g in self.guards.items() if g.refused}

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


read_csv = metrics.read_csv


# -- every topic into flight.mcap -------------------------------------------------------
def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type`` (ImportError / AttributeError / ValueError)."""
    pkg, ns, name = bag.split_type(type_name)
    return getattr(importlib.import_module(f"{pkg}.{ns}"), name)


def _policy(value) -> str:
    return getattr(value, "name", str(value)).lower()


def offered_qos(profile) -> dict:
    """rclpy QoSProfile -> the dict quad_bringup.bag.qos_yaml takes."""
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
    """Records every topic the graph has (discovered every ``period`` s) into ``path``.

    The lockstep topics are held to the record contract: each is taken only from the
    graph's own publisher and only when it is a valid message (anything else is left out
    and counted), and every step of the episode must reach the file. The steps a topic
    misses (refused while a foreign publisher was on it, or lost) are asked for again on
    ``record_replay`` (``ask``) and come back from the publisher's ReplayCache on
    ``replay/<topic>``; ``keeper`` (quad_bringup.steps.StepKeeper, with a step grid) keeps
    every step and says up to which stamp every topic holds every one (what the plant's
    ``record_window`` waits for). quad_bringup.recording.Recording drives both."""

    def __init__(self, node, path, namespace: str = "", period: float = 0.1, taps=None,
                 period_ns: int = 0, publishers: dict | None = None,
                 grids: dict | None = None):
        """``taps(topic)``: a callable also given each message of ``topic``, or None.
        ``period_ns``: the plant's control period (0: no step grid, no repairs).
        ``publishers``: topic -> the node that publishes it in this graph
        (quad_core.contract.publishers of the flying pair of loops; the study's pair by
        default). ``grids``: relative topic -> (period, offset) ns of the topics published
        every few steps (quad_core.contract.frame_grids of the plant's parameters)."""
        from std_msgs.msg import String
        self.node = node
        self.publishers = publishers or contract_publishers()
        self.taps = taps or (lambda topic: None)
        self.namespace = namespace
        # Small chunks: a killed launcher loses at most the one being filled (recover).
        self.bag = bag.BagWriter(path, namespace, chunk_size=256 * 1024)
        self.lock = threading.Lock()
        self.subs: dict = {}
        self.skipped: dict = {}      # topic -> why it is not recorded
        # The lockstep topics of this graph (the sensors' only with the estimator).
        self.lockstep = [bag.resolve(t, namespace) for t in bag.LOCKSTEP_TOPICS
                         if t in self.publishers]
        # The graph's own topics: one publisher each, validated before they are recorded.
        self.ours = {bag.resolve(t, namespace) for t in bag.GUARDED_TOPICS
                     if t in self.publishers}
        self.replays = {replay_topic(t): t for t in self.ours}
        self.guards: dict = {}        # topic -> SourceGuard
        self.malformed: dict = {}     # topic -> messages left out: not a valid message
        # Every step of the episode, per stepped topic (none without a step grid: real time).
        self.stepped = [t for t in self.ours if not t.endswith("/status")]
        self.keeper = StepKeeper(period_ns, self.stepped,
                                 optional=[bag.resolve("ground_truth", namespace)],
                                 grids={bag.resolve(t, namespace): g
                                        for t, g in (grids or {}).items()}) \
            if period_ns else None
        self.replayed = 0
        self._req = node.create_publisher(String, REPLAY_REQUEST_TOPIC, QOS_LOCKSTEP)
        self._req_msg = String()
        self.timer = node.create_timer(period, self.discover)
        self.discover()

    def _log(self, text: str) -> None:
        self.node.get_logger().warning(f"flight.mcap: {text}")

    def discover(self) -> None:
        if self.bag.closed:
            return
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subs or topic in self.skipped or topic in self.replays:
                continue
            if "/replay/" in topic:
                continue             # another graph's replays: not part of this flight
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
            if self.bag.closed:
                return               # the disk refused the channel: the recording ended
            if why:
                self._log(f"no message definition, recorded without: {why}")
            ours = topic in self.ours
            check = self.taps(topic) or (VALIDATORS.get(topic.rsplit("/", 1)[-1])
                                         if ours else None)
            self.subs[topic] = self._subscribe(cls, topic, topic, check, request_qos(profiles),
                                               ours)
            if ours and topic in self.stepped:
                if self.keeper is not None:
                    self.keeper.track(topic)
                rt = replay_topic(topic)
                self.subs[rt] = self._subscribe(cls, rt, topic, check, QOS_RECORD, True,
                                                replay=True)

    def publisher_of(self, topic: str) -> str:
        """The fully qualified name of the graph's node that publishes ``topic`` (one of
        ours, or its replay topic)."""
        ns = "/" + self.namespace.strip("/") if self.namespace.strip("/") else ""
        return f"{ns}/{self.publishers[topic.rsplit('/', 1)[-1]]}"

    def _subscribe(self, cls, name: str, channel: str, check, qos, guarded: bool,
                   replay: bool = False):
        guard = SourceGuard(self.node, name, expected=self.publisher_of(channel)) \
            if guarded else None
        sub = self.node.create_subscription(
            cls, name, self._writer(channel, check, guard, replay), qos, raw=True,
            event_callbacks=guard.event_callbacks() if guard else None)
        if guard is not None:
            guard.attach(sub)
            self.guards[name] = guard
        return sub

    def _writer(self, topic: str, check, guard, replay: bool):
        """A lockstep topic's message is recorded only when it comes from the graph's own
        publisher (``guard``) and is a valid message (``check``: the flight table's
        decoder, which files it too, or a validator); anything else is left out and
        counted (``refused``, ``malformed``), so a reader of flight.mcap only ever meets
        messages the nodes took. A replay is recorded only for a step still missing."""
        stepped = topic in self.stepped
        ch_offset = [None]

        def write(data: bytes) -> None:
            if guard is not None and not guard.ok():
                return
            stamp = None
            if stepped:
                if ch_offset[0] is None:
                    ch = self.bag.channels.get(topic)
                    if ch is None:
                        return
                    ch_offset[0] = ch.stamp_offset
                stamp = bag.read_stamp(data, ch_offset[0])
                if replay and (stamp is None or self.keeper is None
                               or self.keeper.has(topic, stamp)):
                    return
            if check is not None and check(data) is False:
                self.malformed[topic] = self.malformed.get(topic, 0) + 1
                return
            with self.lock:
                if self.bag.closed:
                    return
                self.bag.write(topic, data)
                if self.bag.failed is not None:
                    return           # the disk refused it: not recorded (error)
                if replay:
                    self.replayed += 1
                if stamp is not None and self.keeper is not None:
                    self._file(topic, stamp, data)
        return write

    # -- every step (StepKeeper) ---------------------------------------------------------
    def _file(self, topic: str, stamp: int, data: bytes) -> None:
        """Note that ``topic`` holds ``stamp`` (under self.lock); the episode's first
        ``episode_time`` gives the step grid its start."""
        keeper = self.keeper
        if keeper.start_ns is None and topic.endswith("/episode_time"):
            got = W.decode_time_reference(data)[1]
            if got is not None:
                keeper.start(got[1])
        keeper.file(topic, stamp)

    def missing(self) -> list:
        """Lockstep topics not yet subscribed and matched with the graph's own publisher
        alone (a topic that cannot be recorded is not waited for), as "topic" or "topic
        (who publishes it)". Empty: a flight started now is recorded from its first tick
        (the other topics are latched or not published per step), and no other node
        publishes on its topics."""
        subs = dict(self.subs)
        out = []
        for t in self.lockstep:
            if t in self.skipped:
                continue
            if not (t in subs and subs[t].get_publisher_count() == 1):
                out.append(t)
                continue
            want = self.publisher_of(t)
            names = [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                     for i in self.node.get_publishers_info_by_topic(t)]
            if names != [want]:
                out.append(f"{t} ({', '.join(names)})")
        return out

    def ready(self) -> bool:
        return not self.missing()

    def ask(self, topic: str, first_ns: int, last_ns: int) -> None:
        """Request the steps first..last of ``topic`` again (``replay/<topic>``)."""
        self._req_msg.data = f"{topic} {first_ns} {last_ns}"
        self._req.publish(self._req_msg)

    def may_ask(self, topic: str) -> bool:
        """Whether ``topic`` has the graph's own publisher alone again (the recording is
        still open)."""
        g = self.guards.get(topic)
        return not self.bag.closed and (g is None or g.publishers in (None, 1))

    def refused(self) -> dict:
        """Lockstep messages left out because their topic had a foreign publisher."""
        return {t: g.refused for t, g in self.guards.items() if g.refused}

    def stamp_counts(self) -> dict:
        """Lockstep topic -> steps it holds from the episode start (contiguously or not);
        without a step grid, the distinct stamps of each."""
        if self.keeper is not None and self.keeper.start_ns is not None:
            return self.keeper.counts()
        with self.lock:
            return {t: self.bag.channels[t].stamps for t in self.stepped
                    if t in self.bag.channels and self.bag.channels[t].count}

    @property
    def error(self) -> OSError | None:
        """The disk error that ended the recording (the file keeps what was written
        before it), or None."""
        return self.bag.failed

    def flush(self) -> None:
        """Push what is written so far to the file (a killed launcher loses less)."""
        with self.lock:
            if not self.bag.closed:
                self.bag.flush()

    def close(self) -> dict:
        """Stop recording and finish the file (call when the node no longer spins); a disk
        error leaves it unfinished (quad_bringup.bag.BagWriter.close) and is not raised."""
        self.timer.cancel()
        with self.lock:
            info = self.bag.close()
        info["mcap_skipped_topics"] = dict(self.skipped)
        info["mcap_refused_foreign"] = self.refused()
        info["mcap_refused_malformed"] = dict(self.malformed)
        info["mcap_replay_requests"] = self.keeper.requests if self.keeper else 0
        info["mcap_replayed_messages"] = self.replayed
        return info


def _valid_clock(b) -> bool:
    return len(b) >= 12 and bytes(b[0:4]) in (W.CDR_LE, b"\x00\x00\x00\x00")


def _valid_status(b) -> bool:
    return len(b) >= 8 and bytes(b[0:4]) in (W.CDR_LE, b"\x00\x00\x00\x00")


# Lockstep topics the flight table does not decode: what a valid message looks like.
VALIDATORS = {"clock": _valid_clock, "status": _valid_status,
              "episode_time": lambda b: W.decode_time_reference(b)[1] is not None}


class RecordAck:
    """Acknowledges recorded steps on ``record_ack`` (builtin_interfaces/Time): the stamp
    up to which the recorder holds every lockstep message. The plant (``record_window``)
    never runs more than its window ahead of it, so a recorder on a loaded machine slows
    the flight down instead of losing steps. Sent every ``every_ns`` of recorded time."""

    def __init__(self, node, settled, every_ns: int):
        from builtin_interfaces.msg import Time
        from quad_core.qos import QOS_LOCKSTEP
        self._msg = Time()
        self._pub = node.create_publisher(Time, "record_ack", QOS_LOCKSTEP)
        self.settled = settled
        self.every_ns = every_ns
        self.acked_ns = -1
        self.held = False
        self._lock = threading.Lock()       # hold() against an update() under way

    def hold(self) -> int:
        """Acknowledge nothing more; returns the last stamp acknowledged (-1: none). The
        plant stops within its record_window of it, and what it sent can be recorded whole
        while the nodes are still there to repair it."""
        with self._lock:
            self.held = True
            return self.acked_ns

    def update(self, force: bool = False) -> None:
        with self._lock:
            if self.held:
                return
            ns = self.settled()
            if ns > self.acked_ns and (force or ns - self.acked_ns >= self.every_ns
                                       or self.acked_ns < 0):
                self.acked_ns = ns
                self._msg.sec, self._msg.nanosec = divmod(ns, 1_000_000_000)
                self._pub.publish(self._msg)

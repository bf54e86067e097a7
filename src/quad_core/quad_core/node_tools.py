"""Small pieces every node of the stack shares: QoS, parameters with validation,
exact-stamp synchronisation, refusal counting and a clean ``main``.

The ROS-free code (control laws, dynamics, trajectories, the GA, quad_core.contract and
quad_core.wire) never imports rclpy; the nodes, this module and the tooling that talks to the
graph (the recorder, the launcher, the tuner's workers, the ros2 subset) do.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import os
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Timers that pace I/O or watch for silence run on the steady clock, also under
# use_sim_time: they must fire while simulated time stands still (before the first step, a
# plant waiting for its controllers, a flight that ended). What the nodes stamp
# (/diagnostics) uses the node's clock: the plant's /clock under use_sim_time.
STEADY = Clock(clock_type=ClockType.STEADY_TIME)

# Lockstep traffic: nothing may be lost, one message per topic is in flight at a time.
QOS_LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                          reliability=ReliabilityPolicy.RELIABLE)
# Publishers of lockstep topics are volatile, as tools expect of sensor-style topics: a late
# subscriber (ros2 topic echo, RViz, Foxglove) gets the current message and no history. The
# writer keeps its last 1000 samples (10 s of flight at 100 Hz) only so the reliable
# protocol can re-send to a matched reader that fell behind (descheduled on a loaded machine:
# 1000 covers a ~1 s stall at 10x real time). A recorder's completeness comes from the
# lockstep contract: the plant waits for its acknowledgement (record_window) and a step it
# missed is sent again from the publisher's ReplayCache.
QOS_LOCKSTEP_PUB = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                              reliability=ReliabilityPolicy.RELIABLE)
# Other published topics (path, markers, hand-made inputs in tests): volatile too.
QOS_PUB = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                     reliability=ReliabilityPolicy.RELIABLE)
# Latched status: a late joiner gets the last one.
QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


# -- parameters ------------------------------------------------------------------------
@dataclass
class Param:
    """One declared parameter: default (its type is the parameter's type), description with
    its unit, optional range (inclusive) and read-only flag."""

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False


@dataclass(frozen=True)
class Gain:
    """A gain the GA may tune: a declared double parameter (or elements ``index`` of a
    declared double array, all set to the same value), searched in [low, high] (inside the
    parameter's declared range); ``axis`` (x, y or z) when it acts on one axis only."""

    param: str
    low: float
    high: float
    axis: str = ""
    index: tuple = ()

    @property
    def name(self) -> str:
        return self.param + (f"[{','.join(map(str, self.index))}]" if self.index else "")


def declare(node, params: list, validate, apply) -> dict:
    """Declare ``params`` on ``node`` and install an all-or-nothing validation.

    validate(values: dict) -> None raises ValueError with the reason when the combination is
    not acceptable; apply(values: dict) is called with the full set after a change is
    accepted. Returns the current values. A set of several parameters is checked as a whole:
    either all are accepted or none is.
    """
    for p in params:
        d = ParameterDescriptor(description=p.description, read_only=p.read_only)
        if p.low is not None and isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(p.low),
                                                         to_value=float(p.high), step=0.0)]
        elif p.low is not None and isinstance(p.default, int) \
                and not isinstance(p.default, bool):
            d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high),
                                            step=1)]
        node.declare_parameter(p.name, p.default, d)
    names = [p.name for p in params]
    values = {n: node.get_parameter(n).value for n in names}
    validate(values)  # a bad params file fails at start-up with the reason

    def on_set(changes):
        candidate = dict(values)
        for c in changes:
            if c.name in candidate:
                v = c.value
                if isinstance(v, float) and not math.isfinite(v):
                    return SetParametersResult(successful=False,
                                               reason=f"{c.name}: {v} is not a finite number")
                candidate[c.name] = v
        try:
            validate(candidate)
        except (ValueError, TypeError) as e:
            return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def after_set(changes):
        for c in changes:
            if c.name in values:
                values[c.name] = c.value
        apply(dict(values))

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)
    apply(dict(values))
    return values


# -- synchronisation -------------------------------------------------------------------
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

    This is not authentication: a node that replaces the graph's publisher (the genuine
    one gone, the other alone) is taken like a restarted one. SROS2 is what authenticates
    (docs/faults.md)."""

    def __init__(self, node, topic: str, refusals=None):
        self.node = node
        self.topic = topic
        self.refusals = refusals
        self.publishers = None        # matched publishers, from the events (None: not yet)
        self.in_graph = None          # publishers the graph knows, at the latest event
        self._graph_checked = 0.0
        self.refused = 0
        self.sub = None

    def event_callbacks(self):
        from rclpy.event_handler import SubscriptionEventCallbacks
        return SubscriptionEventCallbacks(matched=self._on_matched)

    def attach(self, sub) -> None:
        self.sub = sub
        self.in_graph = self._graph_count()

    def _graph_count(self):
        try:
            return self.node.count_publishers(self.sub.topic_name if self.sub else self.topic)
        except Exception:            # noqa: BLE001 (a graph query must not end a callback)
            return None

    def _on_matched(self, info) -> None:
        before = self.publishers
        self.publishers = info.current_count
        # A new subscription on a topic that already has two publishers may match one of
        # them first: the graph's own count says there are two.
        self.in_graph = self._graph_count()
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
            infos = self.node.get_publishers_info_by_topic(name)
        except Exception:            # noqa: BLE001 (a graph query must not end a callback)
            return []
        return [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos]

    def ok(self) -> bool:
        """True when a message handled now comes from the topic's only publisher.

        Both counts must say one: the events' (in order with the messages, so a message
        of a publisher that has left since is still refused) and the middleware's current
        one (a new publisher's first message can be handed over a few microseconds before
        its "matched" event is queued; its count is updated by then)."""
        live = self.sub.get_publisher_count() if self.sub is not None else 1
        n = live if self.publishers is None else self.publishers
        if n == 1 and live == 1:
            if self.in_graph in (None, 1):
                return True
            # The graph's count may lag the events (a publisher that has left): look
            # again, at most every 10 ms.
            now = time.monotonic()
            if now - self._graph_checked > 0.01:
                self._graph_checked = now
                self.in_graph = self._graph_count()
                if self.in_graph in (None, 1):
                    return True
        self.refused += 1
        if self.refusals is not None:
            self.refusals.refuse(f"{self.topic}: foreign publisher ({n} publishers)")
        return False


def guarded_subscription(node, msg_type, topic, callback, qos, refusals=None, raw=False):
    """A subscription whose callback only sees messages from the topic's only publisher
    (SourceGuard); returns (subscription, guard)."""
    guard = SourceGuard(node, topic, refusals)

    def cb(msg):
        if guard.ok():
            callback(msg)
    sub = node.create_subscription(msg_type, topic, cb, qos, raw=raw,
                                   event_callbacks=guard.event_callbacks())
    guard.attach(sub)
    return sub, guard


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
        self.replayed = 0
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
                self.replayed += 1


class LockstepInputs:
    """A controller's inputs: subscriptions whose messages are converted, paired by stamp
    and handed to ``on_inputs(stamp_ns, values)``.

    ``inputs`` lists (key, message type, topic, decode): the subscriptions are raw and
    decode (a ``quad_core.wire`` decoder) gets the serialized bytes and returns
    (stamp_ns, value, reason), so no message object is built; a refused message is
    counted in ``refusals``. When the plant re-sends a tick this node already answered,
    the last answer is published again (it may have been lost while the graph was still
    connecting).
    """

    def __init__(self, node, refusals, inputs, on_inputs, replay: ReplayCache | None = None):
        self.refusals = refusals
        self.replay = replay
        self.sync = StampSync([i[0] for i in inputs], on_inputs)
        self.last = ()
        self.guards = {}
        for key, msg_type, topic, decode in inputs:
            _, self.guards[key] = guarded_subscription(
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


# -- refused input -------------------------------------------------------------------
class Refusals:
    """Counts refused inputs by reason, logs them throttled and publishes /diagnostics;
    also the node's own faults (:meth:`fault`, e.g. a solver that did not converge), which
    are counted apart: they are not input.

    The first refusal is reported at once; later ones at most once per ``period`` (wall
    time), and a timer reports the counts that came in since, so none goes unreported."""

    def __init__(self, node, period: float = 2.0, stamp=None):
        """``stamp()``: the builtin_interfaces/Time the reports carry (default: the
        node's clock, the plant's /clock under use_sim_time)."""
        self.node = node
        self._stamp = stamp or (lambda: node.get_clock().now().to_msg())
        self.counts: dict = {}
        self.faults: dict = {}
        self.period = period
        self._last = -math.inf
        self._unreported = 0
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._timer = node.create_timer(period, self._flush, clock=STEADY)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def refuse(self, reason: str) -> None:
        self.counts[reason] = self.counts.get(reason, 0) + 1
        self._unreported += 1
        if time.monotonic() - self._last >= self.period:
            self._flush(reason)

    def fault(self, reason: str) -> None:
        """One of the node's own faults (reported like a refusal, counted apart)."""
        self.faults[reason] = self.faults.get(reason, 0) + 1
        self._unreported += 1
        if time.monotonic() - self._last >= self.period:
            self._flush(reason)

    def _flush(self, reason: str | None = None) -> None:
        if not self._unreported:
            return
        self._last = time.monotonic()
        what = f"{reason}; " if reason else ""
        faults = f"; faults: {self.faults}" if self.faults else ""
        self.node.get_logger().warning(
            f"refused input or fault: {what}{self._unreported} since the last report; "
            f"{self.total} refused in all: {self.counts}{faults}")
        self._unreported = 0
        self.publish()

    def publish(self, extra: dict | None = None) -> None:
        st = DiagnosticStatus()
        st.name = self.node.get_fully_qualified_name()
        st.hardware_id = "quad"
        st.level = DiagnosticStatus.WARN if self.counts or self.faults else DiagnosticStatus.OK
        parts = [f"{self.total} refused inputs"] if self.counts else []
        if self.faults:
            parts.append(f"{sum(self.faults.values())} faults")
        st.message = ", ".join(parts) or "ok"
        vals = {f"refused: {k}": str(v) for k, v in self.counts.items()}
        vals.update({f"fault: {k}": str(v) for k, v in self.faults.items()})
        vals.update(extra or {})
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self._stamp()
        arr.status = [st]
        self._pub.publish(arr)


# -- main ------------------------------------------------------------------------------
def make_executor(context=None):
    """The executor every node spins in: rclpy's C++ EventsExecutor (several times less
    overhead per callback than the SingleThreadedExecutor, whose wait-set rebuild in Python
    costs ~0.4 ms per wake-up; ``./quad bench`` prices both). QUAD_EXECUTOR=single selects
    the classic one."""
    if os.environ.get("QUAD_EXECUTOR", "events") == "single":
        return SingleThreadedExecutor(context=context)
    from rclpy.experimental import EventsExecutor
    return EventsExecutor(context=context)


def spin(executor, context=None, stop=None) -> None:
    """Spin until ``stop()`` is true or the context shuts down.

    A loop of spin_once rather than spin(): in this rclpy build EventsExecutor.spin()
    neither fires timers nor returns on shutdown, while spin_once does both."""
    ok = (lambda: rclpy.ok(context=context)) if context is not None else rclpy.ok
    stop = stop or (lambda: False)
    try:
        while ok() and not stop():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass


def run(node_factory, args=None) -> int:
    """The ``ros2 run`` entry of one node: init rclpy, build the node, spin until SIGINT /
    SIGTERM (or the node is ``done``), tear it down and end the process with its code.

    The signals only set a flag; the spin loop sees it within 0.1 s and the node is torn
    down outside the executor (shutting the context down under a running EventsExecutor
    crashes it), in order: executor, node, context. A node that cannot start (an
    environment rclpy cannot start in, bad parameters) says why in one line and returns 2.

    The node's work is done when the spin loop ends, so the teardown runs under a watchdog:
    if the middleware has not let go within TEARDOWN_TIMEOUT s, the threads' stacks go to
    the log with a warning and the process exits with the node's code (a Ctrl-C always
    ends the node; the log says where it stuck). Only this entry (and the container's,
    quad_bringup.container) ends the process: a node itself is built with
    :func:`build_node` and torn down with :func:`destroy_node`, so several can share one.
    """
    stopping = start_process(args)
    if stopping is None:
        return 2
    node = executor = None
    code = 0
    try:
        node, code = build_node(node_factory)
        if node is None:
            return code              # also the watchdog's, should the teardown hang
        executor = make_executor()
        executor.add_node(node)
        spin(executor, stop=lambda: bool(stopping) or getattr(node, "done", False))
        code = finish_node(node)
    except BaseException:
        # The process ends with os._exit below, which would swallow the exception: a bug's
        # traceback goes to the log here, and the exit code says it failed.
        import traceback
        traceback.print_exc()
        code = 1
    finally:
        _teardown_watchdog(code)
        if executor is not None:
            executor.remove_node(node)
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            _release(node)
        exit_process(code)
    return code


def start_process(args=None):
    """What a process that hosts nodes sets up once, before rclpy: the environment check,
    SIGUSR1 -> every thread's Python stack in the log (stop_all asks for it before it
    SIGKILLs a node that did not exit on SIGINT, so a hang says where it hung), SIGINT /
    SIGTERM -> a flag, the DDS profile, ``rclpy.init(args)``. Returns the flag (a list, not
    empty once a signal came), or None after one line on stderr when rcl refuses."""
    from quad_core.environment import exit_on_bad_environment
    exit_on_bad_environment()    # the nodes' entries check before rclpy loads; this is for
                                 # the ones that start here otherwise (python -m, the tuner)
    import faulthandler
    import signal
    from rclpy.signals import SignalHandlerOptions
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stopping: list = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    from quad_core.dds import use_dds_profile
    use_dds_profile(os.environ)     # e.g. under `ros2 run`; before rclpy makes a participant
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as e:       # noqa: BLE001 (rcl's errors: bad --ros-args, security, ...)
        print(f"[FATAL] cannot start: {_first_line(e)}", file=sys.stderr)
        return None
    return stopping


def build_node(node_factory, what: str = "", **node_kwargs):
    """``node_factory(**node_kwargs)`` -> (node, 0); (None, 2) after one line on stderr
    when a user can fix why it did not start (bad parameters, an rcl refusal such as
    SROS2 Enforce). A bug raises: its traceback belongs in the log. ``what``: the node's
    name in that line (several nodes in one process)."""
    try:
        return node_factory(**node_kwargs), 0
    except Exception as e:   # noqa: BLE001 (bad parameters; rcl: e.g. SROS2 Enforce)
        if not _user_error(e):
            raise
        print(f"[FATAL] cannot start{' ' + what if what else ''}: {_first_line(e)}",
              file=sys.stderr)
        return None, 2


def finish_node(node) -> int:
    """The end of a node's work, the executor stopped: its own threads' work ends first
    (``on_shutdown``, e.g. the tuner's GA); returns its exit code (``exit_code``, 0)."""
    if hasattr(node, "on_shutdown"):
        node.on_shutdown()
    return getattr(node, "exit_code", 0)


def destroy_node(node) -> None:
    """Tear ``node`` down without ending the process: its endpoints, then its helper nodes
    and itself (the node removed from its executor first)."""
    _release(node)
    for n in getattr(node, "helper_nodes", lambda: [])():
        n.destroy_node()
    node.destroy_node()


def exit_process(code: int) -> None:
    """End a process that hosted nodes, with ``code``, once their endpoints are gone.

    What is left is the participant, whose destruction can hang in the middleware while
    holding the GIL, where no watchdog thread can run (seen in CI:
    destroy_when_not_in_use). Peers drop it at its lease (3 s). So the process ends here."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _user_error(e: Exception) -> bool:
    """What a user can cause when starting a node: a bad value or type (our validation,
    rclpy's parameter range and type checks), a bad name, an rcl refusal (e.g. SROS2)."""
    from rclpy.exceptions import NameValidationException, ParameterException
    return isinstance(e, (ValueError, TypeError, ParameterException, NameValidationException)) \
        or type(e).__name__ == "RCLError"


def _release(node) -> None:
    """Destroy every publisher, subscription, client, service and timer of ``node`` and
    of its helper nodes (``helper_nodes``), as rclpy's destroy_node does first."""
    for n in [node, *getattr(node, "helper_nodes", lambda: [])()]:
        for p in list(n.publishers):
            n.destroy_publisher(p)
        for sub in list(n.subscriptions):
            n.destroy_subscription(sub)
        for c in list(n.clients):
            n.destroy_client(c)
        for srv in list(n.services):
            n.destroy_service(srv)
        for t in list(n.timers):
            n.destroy_timer(t)


def _first_line(e: Exception) -> str:
    text = str(e).strip() or type(e).__name__
    return text.splitlines()[0]


TEARDOWN_TIMEOUT = 5.0


def _teardown_watchdog(code: int, timeout: float = TEARDOWN_TIMEOUT) -> None:
    """Exit with ``code`` if the process is still alive ``timeout`` s from now.

    A daemon thread, so a normal exit is never delayed. Python stops daemon threads when
    the interpreter finalizes; a hang there (the middleware's destructors) is caught by
    faulthandler's C thread instead, a little later, which dumps the stacks and exits 1."""
    import faulthandler
    import threading

    def fire():
        time.sleep(timeout)
        print(f"[WARN] teardown did not finish in {timeout:g} s; the threads' stacks "
              f"follow; exiting with {code}", file=sys.stderr, flush=True)
        faulthandler.dump_traceback(all_threads=True)
        os._exit(code)
    threading.Thread(target=fire, name="teardown-watchdog", daemon=True).start()
    faulthandler.dump_traceback_later(timeout + 2.0, exit=True)

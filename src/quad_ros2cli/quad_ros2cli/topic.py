"""``ros2 topic list | info | echo | hz | bw`` with ros2topic's options and output
(ros2cli: ros2topic/verb/{list,info,echo,hz,bw}.py; the endpoint text is rclpy's
TopicEndpointInfo, which ros2topic's info prints)."""
from __future__ import annotations

import argparse
import builtins
import contextlib
import importlib
import math
import threading
import time

DEFAULT_TRUNCATE_LENGTH = 128
DEFAULT_WINDOW_SIZE = 10000
DEFAULT_BW_WINDOW_SIZE = 100
DISCOVERY_TIMEOUT = 5.0
# A participant that missed our first announcements shows up at its next periodic one:
# Fast DDS announces every 3 s (measured here: up to 2.9 s), so a list spins that long.
LIST_SPIN_TIME = 3.0


# -- arguments -------------------------------------------------------------------------
def unsigned_int(text):
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError("value must be non-negative integer")
    return value


def positive_int(text):
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value <= 0:
        raise argparse.ArgumentTypeError("value must be a positive integer")
    return value


def positive_float(text):
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0.0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError("value must be a positive float")
    return value


def add_discovery_arguments(parser, default: float = DISCOVERY_TIMEOUT,
                            listing: bool = False) -> None:
    what = ("Spin time in seconds to wait for discovery; then on while the graph is still "
            "changing" if listing else
            "Longest time in seconds to wait for discovery; returns as soon as the graph "
            "shows what is asked")
    parser.add_argument("--spin-time", type=positive_float, default=default,
                        metavar="SPIN_TIME", help=f"{what} (default: {default:g})")
    parser.add_argument("--no-daemon", action="store_true",
                        help="Accepted for compatibility: this subset never uses a daemon")


# rclpy's short keys (QoSPresetProfiles / QoS*Policy .short_keys() in Jazzy), spelled out
# so that building the parser (help, usage errors, `run`) does not import rclpy.
QOS_PROFILES = ("unknown", "default", "system_default", "sensor_data", "services_default",
                "parameters", "parameter_events", "action_status_default", "best_available")
QOS_HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
QOS_RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
QOS_DURABILITY = ("system_default", "transient_local", "volatile", "unknown",
                  "best_available")


def add_qos_arguments(parser) -> None:
    parser.add_argument("--qos-profile", choices=QOS_PROFILES,
                        default="sensor_data",
                        help="Quality of service preset profile to subscribe with "
                             "(default: sensor_data)")
    parser.add_argument("--qos-depth", metavar="N", type=int,
                        help="Queue size setting to subscribe with (overrides depth value "
                             "of --qos-profile option)")
    parser.add_argument("--qos-history", choices=QOS_HISTORY,
                        help="History of samples setting to subscribe with (overrides "
                             "history value of --qos-profile option, default: keep_last)")
    parser.add_argument("--qos-reliability", choices=QOS_RELIABILITY,
                        help="Quality of service reliability setting to subscribe with "
                             "(overrides reliability value of --qos-profile option, "
                             "default: Compatible profile with running endpoints )")
    parser.add_argument("--qos-durability", choices=QOS_DURABILITY,
                        help="Quality of service durability setting to subscribe with "
                             "(overrides durability value of --qos-profile option, "
                             "default: Compatible profile with running endpoints )")


def add_list_arguments(p) -> None:
    add_discovery_arguments(p, LIST_SPIN_TIME, listing=True)
    p.add_argument("-t", "--show-types", action="store_true",
                   help="Additionally show the topic type")
    p.add_argument("-c", "--count-topics", action="store_true",
                   help="Only display the number of topics discovered")
    # Also an option of `ros2 topic`; SUPPRESS keeps that value when not given here.
    p.add_argument("--include-hidden-topics", action="store_true", default=argparse.SUPPRESS,
                   help="Consider hidden topics as well")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="list full details about each topic")


def add_info_arguments(p) -> None:
    add_discovery_arguments(p)
    p.add_argument("topic_name", help="Name of the ROS topic to get info (e.g. '/chatter')")
    p.add_argument("--verbose", "-v", action="store_true",
                   help="Prints detailed information like the node name, node namespace, "
                        "topic type, topic type hash, GUID, and QoS Profile of the publishers "
                        "and subscribers to this topic")


def add_bw_arguments(p) -> None:
    p.add_argument("topic", help="Topic name to monitor for bandwidth utilization")
    p.add_argument("--window", "-w", type=positive_int, default=DEFAULT_BW_WINDOW_SIZE,
                   metavar="WINDOW",
                   help="maximum window size, in # of messages, for calculating rate "
                        f"(default: {DEFAULT_BW_WINDOW_SIZE})")
    add_discovery_arguments(p)


def add_echo_arguments(p) -> None:
    add_discovery_arguments(p)
    p.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument("message_type", nargs="?",
                   help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    add_qos_arguments(p)
    p.add_argument("--field", type=str, default=None,
                   help="Echo a selected field of a message. Use '.' to select sub-fields. "
                        "For example, to echo the position field of a nav_msgs/msg/Odometry "
                        "message: 'ros2 topic echo /odom --field pose.pose.position'")
    p.add_argument("--full-length", "-f", action="store_true",
                   help="Output all elements for arrays, bytes, and string with a length > "
                        "'--truncate-length', by default they are truncated after "
                        "'--truncate-length' elements with '...'")
    p.add_argument("--truncate-length", "-l", type=unsigned_int,
                   default=DEFAULT_TRUNCATE_LENGTH,
                   help="The length to truncate arrays, bytes, and string to "
                        f"(default: {DEFAULT_TRUNCATE_LENGTH})")
    p.add_argument("--no-arr", action="store_true", help="Don't print array fields of messages")
    p.add_argument("--no-str", action="store_true",
                   help="Don't print string fields of messages")
    p.add_argument("--flow-style", action="store_true",
                   help="Print collections in the flow style")
    p.add_argument("--no-lost-messages", action="store_true",
                   help="Don't report when a message is lost")
    p.add_argument("--filter", dest="filter_expr",
                   help="Python expression to filter messages that are printed. Expression "
                        "can use Python builtins as well as m (the message).")
    p.add_argument("--once", action="store_true",
                   help="Print the first message received and then exit.")
    p.add_argument("--timeout", metavar="N", type=positive_float, default=None,
                   help="Set a timeout in seconds for waiting")


def add_hz_arguments(p) -> None:
    add_discovery_arguments(p)
    p.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument("--window", "-w", dest="window_size", type=unsigned_int,
                   default=DEFAULT_WINDOW_SIZE, metavar="WINDOW",
                   help="window size, in # of messages, for calculating rate "
                        f"(default: {DEFAULT_WINDOW_SIZE})")
    p.add_argument("--filter", dest="filter_expr", default=None, metavar="EXPR",
                   help="only measure messages matching the specified Python expression")
    p.add_argument("--wall-time", dest="use_wtime", default=False, action="store_true",
                   help="calculates rate using wall time which can be helpful when clock is "
                        "not published during simulation")


# -- helpers ---------------------------------------------------------------------------
def get_message(type_name: str):
    """The class of 'pkg/msg/Type' (or 'pkg/Type'); RuntimeError if there is none."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(type_name)
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError) as e:
        raise ValueError(type_name) from e


def expand(session, topic: str) -> str:
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name
    try:
        name = expand_topic_name(topic, session.node.get_name(), session.node.get_namespace())
        validate_full_topic_name(name)
    except Exception as e:  # noqa: BLE001 - rclpy raises several kinds for a bad name
        raise RuntimeError(str(e)) from None
    return name


def topic_types(session, topic: str, include_hidden: bool = True):
    from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
    for name, types in session.node.get_topic_names_and_types():
        if name == topic and (include_hidden or not topic_or_service_is_hidden(name)):
            return types
    return None


def discover_topic(session, topic: str, timeout: float):
    """Spin until ``topic`` is in the graph with a publisher (then a little longer, until
    its publisher count is stable, so that the QoS can be matched to all of them); returns
    its types, or None when the topic did not appear within ``timeout``."""
    n = session.node
    session.wait_until(lambda: topic_types(session, topic) and n.count_publishers(topic),
                       timeout)
    if n.count_publishers(topic):
        session.settle(lambda: n.count_publishers(topic), quiet=0.2, at_most=1.0)
    return topic_types(session, topic)


def msg_class_for(session, topic_arg: str, topic: str, types):
    if types is None:
        return None
    if len(types) > 1:
        raise RuntimeError(f"Cannot echo topic '{topic_arg}', as it contains more than one "
                           f"type: [{', '.join(types)}]")
    try:
        return get_message(types[0])
    except ValueError:
        raise RuntimeError(f"The message type '{types[0]}' is invalid") from None


def compile_filter(expr):
    if not expr:
        return None
    try:
        code = compile(expr, "<filter>", "eval")
    except SyntaxError as e:
        raise RuntimeError(f"Invalid filter expression '{expr}': {e.msg}") from None
    return lambda m: eval(code, {"__builtins__": builtins}, {"m": m})


def choose_qos(session, topic: str, args):
    """ros2topic's echo QoS: explicit --qos-* options win; otherwise the preset, made
    reliable if every publisher is reliable and transient-local if every publisher is
    (a late echo of a latched topic then gets the last message)."""
    from rclpy.qos import (
        QoSDurabilityPolicy,
        QoSHistoryPolicy,
        QoSPresetProfiles,
        QoSProfile,
        QoSReliabilityPolicy,
    )
    p = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    qos = QoSProfile(history=p.history, depth=p.depth, reliability=p.reliability,
                     durability=p.durability, lifespan=p.lifespan, deadline=p.deadline,
                     liveliness=p.liveliness,
                     liveliness_lease_duration=p.liveliness_lease_duration)
    explicit = (args.qos_reliability, args.qos_durability, args.qos_depth, args.qos_history)
    if any(v is not None for v in explicit):
        if args.qos_history:
            qos.history = QoSHistoryPolicy.get_from_short_key(args.qos_history)
        if args.qos_durability:
            qos.durability = QoSDurabilityPolicy.get_from_short_key(args.qos_durability)
        if args.qos_reliability:
            qos.reliability = QoSReliabilityPolicy.get_from_short_key(args.qos_reliability)
        if args.qos_depth is not None and args.qos_depth >= 0:
            qos.depth = args.qos_depth
        elif qos.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL and qos.depth == 0:
            qos.depth = 1
        return qos
    pubs = session.node.get_publishers_info_by_topic(topic)
    if not pubs:
        return qos
    reliable = sum(i.qos_profile.reliability == QoSReliabilityPolicy.RELIABLE for i in pubs)
    latched = sum(i.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL
                  for i in pubs)
    if reliable == len(pubs):
        qos.reliability = QoSReliabilityPolicy.RELIABLE
    else:
        if reliable:
            print("Some, but not all, publishers are offering "
                  "QoSReliabilityPolicy.RELIABLE. Falling back to "
                  "QoSReliabilityPolicy.BEST_EFFORT as it will connect to all publishers")
        qos.reliability = QoSReliabilityPolicy.BEST_EFFORT
    if latched == len(pubs):
        qos.durability = QoSDurabilityPolicy.TRANSIENT_LOCAL
    else:
        if latched:
            print("Some, but not all, publishers are offering "
                  "QoSDurabilityPolicy.TRANSIENT_LOCAL. Falling back to "
                  "QoSDurabilityPolicy.VOLATILE as it will connect to all publishers")
        qos.durability = QoSDurabilityPolicy.VOLATILE
    return qos


def subscribe(session, msg_class, topic, callback, qos, report_lost: bool):
    """The subscription, reporting lost messages as ros2topic's echo does, except for the
    ones reported before the first message arrives: for a transient-local subscription
    those are the publisher's samples that had left its history before we joined (Fast DDS
    announces them as a gap), not messages this echo could have printed."""
    from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
    received = []

    def on_message(msg):
        if not received:
            received.append(True)
        callback(msg)

    def lost(status):
        if not received:
            return
        with contextlib.suppress(BrokenPipeError):   # echo_main sees it at the next print
            print("A message was lost!!!\n\ttotal count change:"
                  f"{status.total_count_change}\n\ttotal count: {status.total_count}",
                  end="---\n")
    if report_lost:
        try:
            return session.node.create_subscription(
                msg_class, topic, on_message, qos,
                event_callbacks=SubscriptionEventCallbacks(message_lost=lost))
        except UnsupportedEventTypeError:
            pass
    return session.node.create_subscription(msg_class, topic, on_message, qos)


# -- verbs -----------------------------------------------------------------------------
def list_main(args):
    from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

    from quad_ros2cli.session import Session
    with Session() as s:
        s.settle_graph(args.spin_time)
        topics = sorted((n, t) for n, t in s.node.get_topic_names_and_types()
                        if args.include_hidden_topics or not topic_or_service_is_hidden(n))
        info = [(n, t, s.node.count_publishers(n), s.node.count_subscribers(n))
                for n, t in topics]
    if args.count_topics:
        print(len(topics))
    elif info:
        print(format_list(info, args.show_types, args.verbose), end="")
    return 0


def format_list(info, show_types: bool = False, verbose: bool = False) -> str:
    """ros2topic's list text for [(name, types, publishers, subscribers)]; with
    ``verbose`` the "Published topics:" and "Subscribed topics:" blocks, each after an
    empty line, of the topics with at least one publisher / subscriber."""
    lines = []
    if verbose:
        for pub in (True, False):
            lines += ["", ("Published" if pub else "Subscribed") + " topics:"]
            for name, types, n_pub, n_sub in info:
                cnt = n_pub if pub else n_sub
                if cnt:
                    kind = ("publisher" if pub else "subscriber") + ("s" if cnt > 1 else "")
                    lines.append(f" * {name} [{', '.join(types)}] {cnt} {kind}")
    else:
        for name, types, _, _ in info:
            lines.append(f"{name} [{', '.join(types)}]" if show_types else name)
    return "".join(line + "\n" for line in lines)


def format_info(types, publishers, subscriptions, verbose: bool = False) -> str:
    """ros2topic's info text: type, publisher count, subscription count; with ``verbose``
    each line and each endpoint (rclpy's TopicEndpointInfo text) followed by an empty
    line."""
    end = "\n\n" if verbose else "\n"
    type_str = types[0] if len(types) == 1 else types
    out = f"Type: {type_str}{end}Publisher count: {len(publishers)}{end}"
    if verbose:
        out += "".join(f"{info}{end}" for info in publishers)
    out += f"Subscription count: {len(subscriptions)}{end}"
    if verbose:
        out += "".join(f"{info}{end}" for info in subscriptions)
    return out


def info_main(args):
    from quad_ros2cli.session import QUIET_PERIOD, Session
    with Session() as s:
        topic = args.topic_name
        n = s.node

        def endpoints():
            types = topic_types(s, topic)
            if types is None:
                return None
            return (tuple(types), tuple(n.get_publishers_info_by_topic(topic)),
                    tuple(n.get_subscriptions_info_by_topic(topic)))

        def fingerprint():
            e = endpoints()
            return e and (e[0], tuple(str(i) for i in e[1]), tuple(str(i) for i in e[2]))

        if not s.wait_until(lambda: topic_types(s, topic), args.spin_time):
            return f"Unknown topic '{topic}'"
        # Endpoints of a topic are discovered one by one, and a participant that missed
        # the first announcements shows up at its next periodic one (~3 s): spin as the
        # list verbs do, then until they settle.
        s.settle(fingerprint, at_least=LIST_SPIN_TIME, quiet=QUIET_PERIOD,
                 at_most=LIST_SPIN_TIME + args.spin_time)
        found = endpoints()
    if found is None:
        return f"Unknown topic '{topic}'"
    print(format_info(*found, verbose=args.verbose), end="")
    return 0


class _Echo:
    def __init__(self, args):
        from quad_ros2cli.convert import message_to_yaml
        self.to_yaml = message_to_yaml
        self.args = args
        self.field = None
        if args.field is not None:
            self.field = [f for f in args.field.split(".") if f]
            if not self.field:
                raise RuntimeError(f"Invalid field value '{args.field}'")
        self.truncate = None if args.full_length else args.truncate_length
        self.filter = compile_filter(args.filter_expr)
        self.done = False
        self.broken = False
        self.error = None

    def __call__(self, msg) -> None:
        if self.done:
            return
        sub = msg
        try:
            for f in self.field or ():
                try:
                    sub = getattr(sub, f)
                except AttributeError as ex:
                    raise RuntimeError(f"Invalid field '{'.'.join(self.field)}': {ex}") \
                        from None
            if self.filter is not None and not self.filter(sub):
                return
        except Exception as e:  # noqa: BLE001 - a filter may raise anything
            self.error, self.done = str(e), True
            return
        if self.args.once:
            self.done = True
        a = self.args
        try:
            if not hasattr(sub, "__slots__"):
                print(sub, end="\n---\n")
            else:
                print(self.to_yaml(sub, truncate_length=self.truncate, no_arr=a.no_arr,
                                   no_str=a.no_str, flow_style=a.flow_style), end="---\n")
        except BrokenPipeError:   # `| head`: raised again outside the executor's callback
            self.broken, self.done = True, True
        except Exception as e:  # noqa: BLE001 - reported by echo_main, not the executor
            self.error, self.done = f"Cannot print the message: {e}", True


def echo_main(args):
    from quad_ros2cli.session import Interrupted, Session
    echo = _Echo(args)
    with Session() as s:
        topic = expand(s, args.topic_name)
        if args.message_type is None:
            types = discover_topic(s, topic, args.spin_time)
            msg_class = msg_class_for(s, args.topic_name, topic, types)
            if msg_class is None:
                print(f"WARNING: topic [{args.topic_name}] does not appear to be published "
                      "yet")
                return "Could not determine the type for the passed topic"
        else:
            try:
                msg_class = get_message(args.message_type)
            except ValueError:
                return "The passed message type is invalid"
            discover_topic(s, topic, args.spin_time)
        qos = choose_qos(s, topic, args)
        subscribe(s, msg_class, topic, echo, qos, not args.no_lost_messages)
        end = math.inf if args.timeout is None else time.monotonic() + args.timeout
        try:
            while not echo.done and time.monotonic() < end:
                s.spin_once(0.1)
        except Interrupted:
            return 0
    if echo.broken:
        raise BrokenPipeError()
    return echo.error or 0


class RateMeter:
    """ros2topic's hz statistics: receive times, inter-arrival intervals over a window,
    one report per second of received messages."""

    def __init__(self, clock, window_size: int, filter_fn=None):
        self.lock = threading.Lock()
        self.clock = clock
        self.window_size = window_size
        self.filter = filter_fn
        self.msg_t0 = -1
        self.msg_tn = 0
        self.last_printed_tn = 0
        self.times: list = []
        self.error = None

    def on_message(self, msg) -> None:
        if self.error is not None:
            return
        try:
            if self.filter is not None and not self.filter(msg):
                return
        except Exception as e:  # noqa: BLE001 - a filter may raise anything
            self.error = str(e)
            return
        with self.lock:
            now = self.clock.now()
            if now.nanoseconds == 0:   # simulated time went back to zero
                if self.times:
                    print("time has reset, resetting counters")
                    self.times = []
                return
            cur = now.nanoseconds
            if self.msg_t0 < 0 or self.msg_t0 > cur:
                self.msg_t0 = self.msg_tn = cur
                self.times = []
            else:
                self.times.append(cur - self.msg_tn)
                self.msg_tn = cur
            if len(self.times) > self.window_size:
                self.times.pop(0)

    def report(self):
        """(rate Hz, min s, max s, std dev s, window) once a second, else None."""
        if not self.times:
            return None
        if self.last_printed_tn == 0:
            self.last_printed_tn = self.msg_tn
            return None
        if self.msg_tn < self.last_printed_tn + 1e9:
            return None
        with self.lock:
            n = len(self.times)
            mean = sum(self.times) / n
            rate = 1.0 / mean if mean > 0.0 else 0.0
            std = math.sqrt(sum((x - mean) ** 2 for x in self.times) / n)
            self.last_printed_tn = self.msg_tn
            return rate * 1e9, min(self.times) * 1e-9, max(self.times) * 1e-9, std * 1e-9, n


def format_rate(rate, lo, hi, std, window) -> str:
    return (f"average rate: {rate:.3f}\n\tmin: {lo:.3f}s max: {hi:.3f}s "
            f"std dev: {std:.5f}s window: {window}")


def hz_main(args):
    from rclpy.clock import Clock, ClockType
    from rclpy.qos import qos_profile_sensor_data

    from quad_ros2cli.session import Interrupted, Session
    filter_fn = compile_filter(args.filter_expr)
    with Session() as s:
        try:
            topic = expand(s, args.topic_name)
            types = discover_topic(s, topic, args.spin_time)
            if types is None:
                # ros2topic's hz waits for the topic to appear (until Ctrl-C).
                print(f"WARNING: topic [{args.topic_name}] does not appear to be published "
                      "yet")
                types = s.wait_until(lambda: topic_types(s, topic), math.inf)
            msg_class = msg_class_for(s, args.topic_name, topic, types)
            clock = Clock(clock_type=ClockType.SYSTEM_TIME) if args.use_wtime \
                else s.node.get_clock()
            meter = RateMeter(clock, args.window_size, filter_fn)
            s.node.create_subscription(msg_class, topic, meter.on_message,
                                       qos_profile_sensor_data)
            while meter.error is None:
                s.spin_once(0.1)
                r = meter.report()
                if r is not None:
                    print(format_rate(*r))
        except Interrupted:
            return 0
    return meter.error


class Bandwidth:
    """ros2topic's bw statistics: arrival time and serialized size of the last ``window``
    messages; the rate is their total size over the time from the first of them to now."""

    def __init__(self, window_size: int):
        self.lock = threading.Lock()
        self.window_size = window_size
        self.times: list = []
        self.sizes: list = []

    def on_message(self, size: int, t: float) -> None:
        with self.lock:
            self.times.append(t)
            self.sizes.append(size)
            if len(self.times) > self.window_size:
                self.times.pop(0)
                self.sizes.pop(0)

    def get_bw(self, now: float):
        """(bytes/s, n, mean, min, max) of the window, or None below two messages."""
        if len(self.times) < 2:
            return None
        with self.lock:
            n = len(self.times)
            t0 = self.times[0]
            if now <= t0:
                self.times, self.sizes = [], []
                return None
            total = sum(self.sizes)
            return total / (now - t0), n, total / n, min(self.sizes), max(self.sizes)


def format_bw(bytes_per_s, n, mean, min_s, max_s) -> str:
    """ros2topic's bw report: B below 1000 B/s, else KB below 1e6 B/s, else MB (all four
    numbers in the unit of the rate)."""
    if bytes_per_s < 1000:
        bw, mean, min_s, max_s = (f"{v:.0f} B" for v in (bytes_per_s, mean, min_s, max_s))
    elif bytes_per_s < 1000000:
        bw, mean, min_s, max_s = (f"{v / 1000:.2f} KB"
                                  for v in (bytes_per_s, mean, min_s, max_s))
    else:
        bw, mean, min_s, max_s = (f"{v / 1000 / 1000:.2f} MB"
                                  for v in (bytes_per_s, mean, min_s, max_s))
    return f"{bw}/s from {n} messages\n\tMessage size mean: {mean} min: {min_s} max: {max_s}"


def bw_main(args):
    from rclpy.qos import qos_profile_sensor_data

    from quad_ros2cli.session import Interrupted, Session
    with Session() as s:
        try:
            topic = expand(s, args.topic)
            types = discover_topic(s, topic, args.spin_time)
            if types is None:
                # ros2topic's bw waits for the topic to appear (until Ctrl-C).
                print(f"WARNING: topic [{args.topic}] does not appear to be published yet")
                types = s.wait_until(lambda: topic_types(s, topic), math.inf)
            msg_class = msg_class_for(s, args.topic, topic, types)
            meter = Bandwidth(args.window)
            s.node.create_subscription(
                msg_class, topic, lambda data: meter.on_message(len(data), time.monotonic()),
                qos_profile_sensor_data, raw=True)
            print(f"Subscribed to [{args.topic}]")
            next_report = time.monotonic() + 1.0
            while True:
                s.spin_once(max(0.0, min(0.1, next_report - time.monotonic())))
                now = time.monotonic()
                if now >= next_report:
                    next_report += 1.0
                    r = meter.get_bw(now)
                    if r is not None:
                        print(format_bw(*r))
        except Interrupted:
            return 0

"""ROS 2 over Fast DDS between two hosts: network namespaces joined by a veth (netns.py).

Host A (10.77.0.1) and host B (10.77.0.2) share nothing but the veth: not the loopback, not
/dev/shm (B has a private tmpfs there). What a graph needs across them, measured here:

* the same ROS_DOMAIN_ID on both and a discovery path: ``ROS_STATIC_PEERS`` naming the other
  host, with the range graph_env sets (LOCALHOST: rmw_fastrtps then sends SPDP by unicast to
  127.0.0.1 and to the named hosts, 32 participant ports each, no multicast), or
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (SPDP multicast on the link). With LOCALHOST and
  no peers the two never meet.
* nothing else: the stack's Fast DDS profile stays as it is. Fast DDS 2.14 tells hosts
  apart by the host id in the GUID prefix (an MD5 of the host's IPv4 addresses), which
  differs between the namespaces, so it does not use its shared-memory transport across
  them and every byte goes over the veth, with /dev/shm shared too (case ``shared-shm``).

Run as a script, this file is also the peers the tests start in the hosts (``pub``, ``sub``,
``probe``); they report on stdout, one line per event.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

import netns
from netns import Peer
from quad_bringup.graph import (find_executable, graph_env, node_args, pick_domain_id,
                                release_domain_id)

COUNT = 1000
SIZE = 1000                 # bytes of String.data per message
PAYLOAD = COUNT * SIZE
PEER = str(Path(__file__).resolve())


# --- the tests (in the host namespace) ---------------------------------------------------



@pytest.fixture
def two_hosts_ok():
    ok, why = netns.available()
    if not ok:
        pytest.skip(why)


@pytest.fixture
def net(two_hosts_ok):
    with netns.TwoHosts() as n:
        yield n


@pytest.fixture
def domain():
    d = pick_domain_id()
    yield d
    release_domain_id(d)


def host_env(domain: int, net, host: str, how: str) -> dict:
    """The environment of a graph on ``host`` (graph_env's) that reaches the other host:
    ``peers`` (ROS_STATIC_PEERS = the other host), ``peer-in-B`` (only B names A),
    ``subnet`` (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) or ``localhost`` (graph_env as is)."""
    env = graph_env(domain)            # ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the profile
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)      # would override both
    if how == "peers" or (how == "peer-in-B" and host == "B"):
        return net.ros_env(host, env)
    if how == "subnet":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    return env


def counters(net) -> dict:
    """(host, interface) -> the interface's counters, for the veth end and lo of each."""
    return {(h, d): net.counters(h, d) for h in "AB" for d in (net.dev[h], "lo")}


def traffic(net, before: dict) -> dict:
    now = counters(net)
    return {k: {c: now[k][c] - before[k][c] for c in now[k]} for k in now}


def start_pair(net, domain: int, how: str):
    sub = Peer(net, "A", [sys.executable, PEER, "sub", COUNT], host_env(domain, net, "A", how))
    pub = Peer(net, "B", [sys.executable, PEER, "pub", COUNT, SIZE],
               host_env(domain, net, "B", how))
    return sub, pub


@pytest.mark.parametrize("how", ["peers", "peer-in-B", "subnet", "shared-shm"])
def test_messages_cross_the_veth(how, two_hosts_ok, domain):
    """A reliable publisher in B and a subscriber in A exchange COUNT messages of SIZE bytes,
    all of them in order, and the veth carries at least that many bytes. ``shared-shm``: the
    ``peers`` case with B on the machine's /dev/shm (as a bare ``unshare -n`` leaves it)."""
    with netns.TwoHosts(private_shm=how != "shared-shm") as net:
        before = counters(net)
        sub, pub = start_pair(net, domain, "peers" if how == "shared-shm" else how)
        try:
            sub.wait("matched", 15)
            assert sub.wait("received", 20) == f"received {COUNT} in order"
            pub.wait("acked", 10)
            moved = traffic(net, before)
        finally:
            codes = {"sub": sub.stop(), "pub": pub.stop()}
        print(f"{how}: payload {PAYLOAD} B; veth A rx {moved['A', 'va']['rx_bytes']} B "
              f"({moved['A', 'va']['rx_packets']} packets), B tx "
              f"{moved['B', 'vb']['tx_bytes']} B; lo A {moved['A', 'lo']['rx_bytes']} B, "
              f"lo B {moved['B', 'lo']['rx_bytes']} B")
        assert codes == {"sub": 0, "pub": 0}, (codes, sub.output(), pub.output())
        assert moved["A", "va"]["rx_bytes"] >= PAYLOAD
        assert moved["B", "vb"]["tx_bytes"] >= PAYLOAD
        # lo carries only the LOCALHOST discovery's probes, none of the data.
        assert moved["A", "lo"]["rx_bytes"] < PAYLOAD / 2
        assert moved["B", "lo"]["rx_bytes"] < PAYLOAD / 2


def test_no_path_no_discovery(net, domain):
    """The same pair with LOCALHOST discovery and no peers (graph_env as it is): they never
    see each other, so what crossed above needed the link."""
    sub, pub = start_pair(net, domain, "localhost")
    try:
        sub.wait("started", 15)
        pub.wait("started", 15)
        before = counters(net)
        # Both participants are up: watch for 4 s (the pair above matches in under 1 s).
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:
            assert not sub.said("matched") and not pub.said("matched"), (sub.output(),
                                                                        pub.output())
            assert sub.proc.poll() is None and pub.proc.poll() is None, (sub.output(),
                                                                        pub.output())
            time.sleep(0.05)
        moved = traffic(net, before)
    finally:
        codes = {"sub": sub.stop(), "pub": pub.stop()}
    assert codes == {"sub": 0, "pub": 0}, (codes, sub.output(), pub.output())
    assert sub.lines == ["started", "interrupted"], sub.output()
    assert pub.lines == ["started", "interrupted"], pub.output()
    assert moved["A", "va"]["rx_bytes"] < 10_000       # no DDS on the link at all


def test_plant_in_b_seen_from_a(net, domain):
    """The stack's plant (autostart false, as a worker graph starts it) in host B; an rclpy
    node in host A sees the node and its reset service."""
    plant = find_executable("quad_sim", "plant")
    worker = Peer(net, "B", [plant, "--ros-args",
                             *node_args("quad_sim", "tuned", {"autostart": "false"})],
                  host_env(domain, net, "B", "peers"))
    probe = Peer(net, "A", [sys.executable, PEER, "probe", "plant", "/plant/reset"],
                 host_env(domain, net, "A", "peers"))
    try:
        assert probe.wait("seen", 30) == "seen plant /plant/reset std_srvs/srv/Trigger"
    finally:
        codes = {"probe": probe.stop(), "plant": worker.stop()}
    assert codes == {"probe": 0, "plant": 0}, (codes, probe.output(), worker.output())


# --- the peers (run in the namespaces) ---------------------------------------------------

def _peer(kind: str, args: list) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    def say(*words):
        print(*words, flush=True)

    import signal
    from rclpy.signals import SignalHandlerOptions
    stopping: list = []

    def spin_until(done):
        while not done():
            if stopping:
                raise KeyboardInterrupt
            rclpy.spin_once(node, timeout_sec=0.05)

    # SIGINT sets a flag, as the nodes take it: rclpy's own handler shuts the context down
    # under a spin_once, which then raises either ExternalShutdownException or, in a race,
    # an RCLError from rcl_wait ("context is not valid"; seen once in a full test run).
    signal.signal(signal.SIGINT, lambda *_: stopping.append(True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"netns_{kind}")
    try:
        say("started")
        if kind in ("pub", "sub"):
            count = int(args[0])
            qos = QoSProfile(depth=count, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE)
        if kind == "pub":
            size = int(args[1])
            pub = node.create_publisher(String, "netns_chatter", qos)
            spin_until(lambda: pub.get_subscription_count() > 0)
            say("matched")
            for i in range(count):
                pub.publish(String(data=f"{i:08d} ".ljust(size, "x")))
            say("published", count)
            while not pub.wait_for_all_acked(Duration(seconds=0.2)):
                if stopping:
                    raise KeyboardInterrupt
            say("acked")
        elif kind == "sub":
            seen = []
            sub = node.create_subscription(String, "netns_chatter",
                                           lambda m: seen.append(int(m.data[:8])), qos)
            spin_until(lambda: sub.get_publisher_count() > 0)
            say("matched")
            spin_until(lambda: len(seen) >= count)
            say("received", len(seen), "in order" if seen == list(range(count))
                else f"out of order: {seen[:20]}")
        elif kind == "probe":
            name, service = args
            spin_until(lambda: name in node.get_node_names()
                       and service in dict(node.get_service_names_and_types()))
            say("seen", name, service,
                ",".join(dict(node.get_service_names_and_types())[service]))
        spin_until(lambda: False)            # until SIGINT
    except (KeyboardInterrupt, ExternalShutdownException):
        say("interrupted")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 1


if __name__ == "__main__":
    sys.exit(_peer(sys.argv[1], sys.argv[2:]))

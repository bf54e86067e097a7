"""The floor: the graph's per-step message pattern through bare rclpy, no control work.

``pattern(domain)`` reads the pattern off a live graph (a ``./quad fly`` in that domain):
for every stepped topic of quad_core.contract, its publisher, the nodes that subscribe to
it and the serialized size of one of its messages. ``run(pattern, layout)`` then sends
that pattern through bare raw publishers and subscriptions (same QoS, same Fast DDS
profile, the EventsExecutor), one node per node of the graph: the plant's node publishes
its step's messages; a node that publishes stepped topics answers once it has one message
on each of its stepped inputs (``/clock`` excepted: the controllers take it as their time
source, not as an input); a node that publishes none only receives (the recorder). The
plant starts the next step once it has its inputs: the lockstep's chain, with nothing
computed. ``layout`` groups the nodes into processes; each group is one process running
``floor.py --worker``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

HERE = Path(__file__).resolve()
CLOCK = "clock"
WARMUP_STEPS = 200


def pattern(domain: int, timeout: float = 60.0) -> dict:
    """{topic: {"publisher", "subscribers": [node], "size": bytes}} of the stepped topics
    of the graph flying in ``domain`` (fully qualified names, no namespace)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from quad_core.contract import BY_NAME, STEPPED, publishers
    from quad_core.qos import QOS_LOCKSTEP
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("floor_probe", context=ctx)
    in_graph = publishers()          # the default graph's topics (no sensors: no imu)
    topics = [BY_NAME[t] for t in STEPPED if t in in_graph]
    sizes: dict = {}
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        for t in topics:
            node.create_subscription(message_type(t.name), "/" + t.name,
                                     lambda b, n=t.name: sizes.setdefault(n, len(b)),
                                     QOS_LOCKSTEP, raw=True)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
            out = _read_graph(node, topics, sizes)
            names = [n for v in out.values() for n in [v["publisher"], *v["subscribers"]]]
            if len(sizes) == len(topics) and all(v["publisher"] for v in out.values()) \
                    and not any(n.startswith("_NODE_NAME_UNKNOWN") for n in names):
                return out
        raise RuntimeError(f"the graph in domain {domain} was not all discovered in "
                           f"{timeout:g} s: {out}")
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def _read_graph(node, topics, sizes: dict) -> dict:
    out = {}
    for t in topics:
        subs = sorted(i.node_name for i in node.get_subscriptions_info_by_topic("/" + t.name)
                      if i.node_name != "floor_probe")
        pubs = [i.node_name for i in node.get_publishers_info_by_topic("/" + t.name)]
        out[t.name] = {"type": t.type, "publisher": pubs[0] if len(pubs) == 1 else "",
                       "subscribers": subs, "size": sizes.get(t.name, 0)}
    return out


def message_type(topic: str):
    """The message class of a topic of the contract (quad_core.messages.message_type)."""
    from quad_core.messages import message_type as of_contract
    return of_contract(topic)


def deliveries(pat: dict) -> int:
    return sum(len(v["subscribers"]) for v in pat.values())


class FloorNode:
    """One node of the pattern: raw publishers of its topics, raw subscriptions of its
    inputs; answers a step once every gating input has a message (counts, no stamps)."""

    def __init__(self, name: str, pat: dict, ctx, payload: dict, first: str):
        import rclpy
        from quad_core.qos import QOS_LOCKSTEP, QOS_LOCKSTEP_PUB
        self.node = rclpy.create_node(name, context=ctx, enable_rosout=False,
                                      start_parameter_services=False)
        self.pubs = [(self.node.create_publisher(message_type(t), "/" + t,
                                                 QOS_LOCKSTEP_PUB), payload[t])
                     for t, v in pat.items() if v["publisher"] == name]
        self.gates = [t for t, v in pat.items()
                      if name in v["subscribers"] and self.pubs and t != CLOCK]
        self.have = dict.fromkeys(self.gates, 0)
        self.subs = [self.node.create_subscription(message_type(t), "/" + t,
                                                   lambda b, t=t: self._on(t), QOS_LOCKSTEP,
                                                   raw=True)
                     for t, v in pat.items() if name in v["subscribers"]]
        self.is_first = name == first
        self.steps, self.t_warm, self.t_end, self.target = 0, None, None, 0

    def _on(self, topic: str) -> None:
        if topic not in self.have:
            return
        self.have[topic] += 1
        if all(self.have.values()):
            for t in self.have:
                self.have[t] -= 1
            if self.is_first:
                self._step_done()
            else:
                self.publish()

    def publish(self) -> None:
        for pub, data in self.pubs:
            pub.publish(data)

    def _step_done(self) -> None:
        self.steps += 1
        if self.steps == WARMUP_STEPS:
            self.t_warm = time.perf_counter()
        if self.steps >= self.target:
            self.t_end = time.perf_counter()
            return
        self.publish()

    def connected(self, pat: dict) -> bool:
        """Every publisher matched by all of its topic's subscribers, every subscription
        by its publisher."""
        ok = all(pub.get_subscription_count() >= len(pat[pub.topic_name.lstrip("/")]
                                                     ["subscribers"]) for pub, _ in self.pubs)
        return ok and all(s.get_publisher_count() >= 1 for s in self.subs)


def _graph_complete(node, pat: dict) -> bool:
    """Every topic of the pattern has its publisher and all its subscribers in the graph."""
    return all(node.count_publishers("/" + t) >= 1
               and node.count_subscribers("/" + t) >= len(v["subscribers"])
               for t, v in pat.items())


def worker(spec: dict) -> int:
    """One process of a layout: its nodes; the group with the plant drives ``steps`` steps
    and prints {"ms_per_step"}; the others spin until SIGINT/SIGTERM."""
    import rclpy
    from quad_core.dds import use_dds_profile
    from quad_core.node_tools import STOP_CHECK_PERIOD, make_executor, spin_for
    use_dds_profile(os.environ)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    rclpy.init(args=[])
    pat, first = spec["pattern"], spec["first"]
    payload = {t: bytes(v["size"]) for t, v in pat.items()}
    nodes = [FloorNode(n, pat, rclpy.get_default_context(), payload, first)
             for n in spec["nodes"]]
    ex = make_executor()
    for n in nodes:
        ex.add_node(n.node)
    head = next((n for n in nodes if n.is_first), None)
    settled = None
    while not stop:
        spin_for(ex, STOP_CHECK_PERIOD)        # as a node's main thread spins (node_tools.spin)
        if head is not None and head.target == 0 and settled is None \
                and all(n.connected(pat) for n in nodes) and _graph_complete(head.node, pat):
            settled = time.monotonic() + 1.0   # bench only: the other processes' matching
        if settled is not None and head.target == 0 and time.monotonic() > settled:
            head.target = WARMUP_STEPS + spec["steps"]
            head.publish()
        if head is not None and head.t_end is not None:
            print(json.dumps({"ms_per_step": (head.t_end - head.t_warm) * 1e3
                              / spec["steps"]}), flush=True)
            break
    for n in nodes:
        ex.remove_node(n.node)
    ex.shutdown(timeout_sec=1.0)
    sys.stdout.flush()
    os._exit(0)


# The layouts whose plant process holds the graph's nodes together, as the container does:
# it publishes as the container does (quad_core.dds.publish_in_thread).
IN_THREAD = ("one_process", "composed")


def run(pat: dict, layout: list, steps: int = 2000, env=None, in_thread=False) -> float:
    """ms per step of the pattern with the nodes grouped into processes by ``layout``
    (lists of node names); the group holding the plant's node reports, and with
    ``in_thread`` publishes as the container does."""
    from quad_bringup.graph import graph_env, pick_domain_id, release_domain_id
    from quad_core.dds import publish_in_thread
    first = pat[CLOCK]["publisher"]
    procs = []
    domain = pick_domain_id()       # a domain of its own: its nodes carry the graph's names
    env = graph_env(domain, env)
    try:
        for group in layout:
            spec = {"pattern": pat, "nodes": group, "first": first, "steps": steps}
            head = first in group
            procs.append((head, subprocess.Popen(
                [sys.executable, str(HERE), "--worker", json.dumps(spec)],
                env=publish_in_thread(dict(env)) if head and in_thread else env,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
        (head,) = [p for is_head, p in procs if is_head]
        out, err = head.communicate(timeout=600)
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        if not lines:
            raise RuntimeError(f"floor worker failed: {err[-2000:]}")
        return json.loads(lines[-1])["ms_per_step"]
    finally:
        for _, p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for _, p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
        release_domain_id(domain)


def layouts(pat: dict, graph_nodes: list) -> dict:
    """The floor's process layouts: everything in one process; as a composed flight lays
    the nodes out (the graph's nodes and their helpers in one, the recorder's process
    apart); one process per process of a separate flight."""
    names = sorted({n for v in pat.values() for n in [v["publisher"], *v["subscribers"]]
                    if n})
    own = {g: [n for n in names if n == g or n.startswith(g + "_")] for g in graph_nodes}
    in_graph = {n for ns in own.values() for n in ns}
    rest = [n for n in names if n not in in_graph]
    return {"one_process": [names],
            "composed": [sorted(in_graph), rest] if rest else [sorted(in_graph)],
            "separate": [ns for ns in own.values() if ns] + ([rest] if rest else [])}


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        raise SystemExit(worker(json.loads(sys.argv[2])))
    raise SystemExit("floor.py is run by bench.py (bench_floor)")

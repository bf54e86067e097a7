"""launch_testing-style harness: node processes in a ROS domain of their own, a probe node
in the test process, waits on conditions with timeouts, SIGINT shutdown, exit codes."""
from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import rclpy
from rclpy.signals import SignalHandlerOptions

from quad_bringup.graph import (NODES, Process, graph_env, node_args, pick_domain_id,
                                release_domain_id, stop_all)
from quad_core.dds import use_dds_profile
from quad_core.node_tools import make_executor, spin


def double_param(name, value):
    """An rcl_interfaces Parameter of type double."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                     double_value=value))


def wait_for(predicate, timeout: float, what: str, poll: float = 0.02):
    """Poll ``predicate`` until it returns a truthy value; fail with ``what`` on timeout."""
    deadline = time.monotonic() + timeout
    while True:
        v = predicate()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(poll)


class Graph:
    """Start nodes with ``start(pkg, exe, params, config)``; probe with ``self.node``."""

    def __init__(self, log_dir: Path):
        self.domain = pick_domain_id()
        self.env = graph_env(self.domain)
        self.log_dir = log_dir
        self.procs: list = []
        self.ctx = rclpy.Context()
        use_dds_profile(os.environ)      # the probe's participant as the nodes' (one per process)
        rclpy.init(context=self.ctx, domain_id=self.domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("probe", context=self.ctx)
        self.executor = make_executor(self.ctx)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=spin, args=(self.executor, self.ctx),
                                        daemon=True)
        self._thread.start()

    def start(self, package: str, executable: str, params: dict | None = None,
              config: str | None = "tuned", extra_args: list | None = None,
              name: str | None = None, namespace: str = "") -> Process:
        args = node_args(package, config, params, namespace) + (extra_args or [])
        p = Process(package, executable, args, self.env, self.log_dir,
                    name=name or f"{package}_{executable}_{len(self.procs)}")
        self.procs.append(p)
        return p

    def start_stack(self, config: str = "tuned", plant: dict | None = None,
                    mpc: dict | None = None, backstepping: dict | None = None,
                    reference: dict | None = None, namespace: str = "") -> dict:
        params = {"quad_sim": plant, "quad_trajectory": reference,
                  "quad_backstepping": backstepping, "quad_mpc": mpc}
        return {node: self.start(pkg, exe, params[pkg], config, namespace=namespace)
                for pkg, exe, node in NODES}

    def call(self, srv_type, name: str, request, timeout: float = 20.0, attempts: int = 4):
        """Call a service and return its response. A request is sent again if no answer
        comes: a client can see a server before the server can answer it (DDS matches
        the request and the response topics separately)."""
        cli = self.node.create_client(srv_type, name)
        wait_for(cli.service_is_ready, timeout, f"service {name}")
        for _ in range(attempts):
            fut = cli.call_async(request)
            deadline = time.monotonic() + timeout / attempts
            while not fut.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            if fut.done():
                return fut.result()
            cli.remove_pending_request(fut)
        raise AssertionError(f"no answer from {name} after {attempts} tries")

    def begin(self, subscriptions, plant: str = "/plant") -> None:
        """Start the first episode of a plant run with autostart false, once every given
        probe subscription is connected, so the probe sees the flight from its first step."""
        from std_srvs.srv import Trigger
        wait_for(lambda: all(s.get_publisher_count() > 0 for s in subscriptions), 60,
                 "probe subscriptions connected")
        res = self.call(Trigger, f"{plant}/reset", Trigger.Request())
        assert res.success, res.message

    def fill(self, box: list, msg_type, topic: str, stamp_of, want, timeout: float = 30.0):
        """Add to ``box`` the steps ``want`` (stamps, ns) of ``topic`` the probe missed, asked
        again from the publisher's ReplayCache (``replay/<topic>``), as the launcher's
        recorder does: the lockstep topics are volatile, so a reader the publisher matched
        a few steps late gets nothing of those steps otherwise."""
        from std_msgs.msg import String
        from quad_core.qos import QOS_LOCKSTEP
        from quad_core.replay import REPLAY_REQUEST_TOPIC, replay_topic
        name = self.node.resolve_topic_name(topic)
        self.node.create_subscription(msg_type, replay_topic(name), box.append, QOS_LOCKSTEP)
        req = self.node.create_publisher(String, REPLAY_REQUEST_TOPIC, QOS_LOCKSTEP)

        def complete():
            missing = sorted(set(want) - {stamp_of(m) for m in list(box)})
            if missing:
                req.publish(String(data=f"{name} {missing[0]} {missing[-1]}"))
            return not missing
        wait_for(complete, timeout, f"the steps of {name} the probe missed", poll=0.2)

    def stop(self) -> dict:
        return stop_all([p for p in self.procs if p.proc.returncode is None or p.alive()])

    def close(self) -> None:
        stop_all(self.procs)
        rclpy.shutdown(context=self.ctx)
        self._thread.join(timeout=5)
        self.node.destroy_node()
        release_domain_id(self.domain)

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.log_tail(40)}" for p in self.procs)

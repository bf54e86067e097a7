"""The short-lived node every graph verb works through, without a daemon.

ros2cli without its daemon creates a hidden node, spins it so that discovery can happen,
then asks the graph. Here the node is spun (spin_once, quad_core.node_tools.make_executor)
until the graph shows what the verb asks for, or a timeout: a verb about one topic or node
waits for that one (and returns as soon as it is there), a list verb spins its --spin-time
and then until the graph has stopped changing.
"""
from __future__ import annotations

import contextlib
import os
import signal
import time

import rclpy
from rclpy.signals import SignalHandlerOptions

from quad_core.node_tools import make_executor

HIDDEN_NODE_PREFIX = "_"
# How long the graph must stay unchanged before a list verb trusts it (s).
QUIET_PERIOD = 0.5


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived while waiting."""


class Session:
    """A hidden node ``_ros2cli_<pid>`` in a context of its own; use as a context manager.

    SIGINT / SIGTERM only set ``self.stopping`` (as in quad_core.node_tools.run); the wait
    loops see it within one spin and stop.
    """

    def __init__(self):
        self.stopping = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)
        self.ctx = rclpy.Context()
        rclpy.init(args=[], context=self.ctx, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"{HIDDEN_NODE_PREFIX}ros2cli_{os.getpid()}",
                                      context=self.ctx, start_parameter_services=False,
                                      enable_rosout=False)
        self.executor = make_executor(self.ctx)
        self.executor.add_node(self.node)

    def _on_signal(self, *_):
        self.stopping = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self) -> None:
        with contextlib.suppress(Exception):   # tearing down: nothing left to report to
            self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        if self.ctx.ok():
            rclpy.shutdown(context=self.ctx)

    # -- spinning ------------------------------------------------------------------------
    def spin_once(self, timeout: float = 0.05) -> None:
        if self.stopping:
            raise Interrupted()
        self.executor.spin_once(timeout_sec=timeout)
        if self.stopping:
            raise Interrupted()

    def wait_until(self, predicate, timeout: float, poll: float = 0.05):
        """Spin until ``predicate()`` is truthy (returns its value) or ``timeout`` s have
        passed (returns the last value)."""
        deadline = time.monotonic() + timeout
        while True:
            v = predicate()
            if v or time.monotonic() >= deadline:
                return v
            self.spin_once(min(poll, max(0.0, deadline - time.monotonic())))

    def settle(self, fingerprint, at_least: float = 0.0, quiet: float = QUIET_PERIOD,
               at_most: float = 10.0):
        """Spin for ``at_least`` s and then until ``fingerprint()`` has not changed for
        ``quiet`` s (never longer than ``at_most`` s); returns the last fingerprint."""
        start = time.monotonic()
        last, changed = fingerprint(), start
        while True:
            now = time.monotonic()
            if (now - start >= at_least and now - changed >= quiet) or now - start >= at_most:
                return last
            self.spin_once(0.05)
            cur = fingerprint()
            if cur != last:
                last, changed = cur, time.monotonic()

    # -- the graph -----------------------------------------------------------------------
    def graph_fingerprint(self):
        n = self.node
        return (tuple(sorted(n.get_node_names_and_namespaces())),
                tuple((t, tuple(ty)) for t, ty in sorted(n.get_topic_names_and_types())),
                tuple((s, tuple(ty)) for s, ty in sorted(n.get_service_names_and_types())))

    def settle_graph(self, spin_time: float) -> None:
        """For a list verb, which has nothing particular to wait for: spin ``spin_time`` s
        (ros2cli's no-daemon behaviour), then on while the graph is still changing."""
        self.settle(self.graph_fingerprint, at_least=spin_time, at_most=spin_time + 5.0)

    def node_names(self, include_hidden: bool = False) -> list:
        """[(name, namespace, full_name)] of the nodes in the graph, ours excluded."""
        own = self.node.get_fully_qualified_name()
        out = []
        for name, ns in self.node.get_node_names_and_namespaces():
            full = ns + ("" if ns.endswith("/") else "/") + name
            if full == own or not name:
                continue
            if include_hidden or not name.startswith(HIDDEN_NODE_PREFIX):
                out.append((name, ns, full))
        return out

    def wait_for_node(self, full_name: str, timeout: float, include_hidden: bool = False):
        return self.wait_until(
            lambda: any(n[2] == full_name for n in self.node_names(include_hidden)), timeout)

    # -- services ------------------------------------------------------------------------
    def call(self, srv_type, name: str, request, timeout: float = 5.0,
             attempts: int = 4):
        """Call service ``name``; None if it never became ready within ``timeout``.

        A request with no answer is sent again (with a longer wait each time): a client can
        see a server before the server's answers can reach it, because DDS matches the
        request and the response topics separately (test/integration/harness.py does the
        same). Raises TimeoutError if no answer comes at all."""
        cli = self.node.create_client(srv_type, name)
        try:
            if not self.wait_until(cli.service_is_ready, timeout):
                return None
            wait = 1.0
            for _ in range(attempts):
                fut = cli.call_async(request)
                self.wait_until(fut.done, wait)
                if fut.done():
                    if fut.exception() is not None:
                        raise RuntimeError(str(fut.exception()))
                    return fut.result()
                cli.remove_pending_request(fut)
                wait *= 2.0
            raise TimeoutError(f"no answer from service '{name}'")
        finally:
            self.node.destroy_client(cli)

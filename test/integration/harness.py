"""launch_testing-style harness: node processes in a ROS domain of their own, a probe node
in the test process, waits on conditions with timeouts, SIGINT shutdown, exit codes."""
from __future__ import annotations

import threading
import time
from pathlib import Path

import rclpy
from rclpy.signals import SignalHandlerOptions

from quad_sim.graph import (Process, config_file, graph_env, pick_domain_id,
                            release_domain_id, stop_all)
from quad_sim.node_tools import make_executor, spin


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
        rclpy.init(context=self.ctx, domain_id=self.domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("probe", context=self.ctx)
        self.executor = make_executor(self.ctx)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=spin, args=(self.executor, self.ctx),
                                        daemon=True)
        self._thread.start()
        self.exit_codes: dict = {}

    def start(self, package: str, executable: str, params: dict | None = None,
              config: str | None = "tuned", extra_args: list | None = None,
              name: str | None = None) -> Process:
        args = []
        if config:
            args += ["--params-file", str(config_file(package, config))]
        for k, v in (params or {}).items():
            args += ["-p", f"{k}:={v}"]
        args += extra_args or []
        p = Process(package, executable, args, self.env, self.log_dir,
                    name=name or f"{package}_{executable}_{len(self.procs)}")
        self.procs.append(p)
        return p

    def start_stack(self, config: str = "tuned", plant: dict | None = None,
                    mpc: dict | None = None, backstepping: dict | None = None,
                    reference: dict | None = None, namespace: str = "") -> dict:
        ns = ["-r", f"__ns:={namespace}"] if namespace else []
        return {
            "plant": self.start("quad_sim", "plant", plant, config, ns),
            "reference": self.start("quad_trajectory", "reference", reference, config, ns),
            "backstepping": self.start("quad_backstepping", "controller", backstepping,
                                       config, ns),
            "mpc": self.start("quad_mpc", "controller", mpc, config, ns),
        }

    def stop(self) -> dict:
        self.exit_codes = stop_all([p for p in self.procs if p.proc.returncode is None
                                    or p.alive()])
        return self.exit_codes

    def close(self) -> None:
        stop_all(self.procs)
        rclpy.shutdown(context=self.ctx)
        self._thread.join(timeout=5)
        self.node.destroy_node()
        release_domain_id(self.domain)

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.log_tail(15)}" for p in self.procs)

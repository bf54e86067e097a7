"""The engine across two hosts (netns.py: two network namespaces joined by a veth): the Dask
scheduler and an engine worker on host A, an engine worker on host B (its own /dev/shm),
``compare --scheduler`` on A. Each engine worker flies its episodes on a graph of its own
machine; only jobs and records cross the veth. B's worker is killed (SIGKILL) mid-campaign:
the engine flies its episodes on A, and the table is byte-identical to the one-machine
table. Then a coordinator killed with SIGKILL leaves no node running on A or B."""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest

import netns
from netns import Peer
from harness import wait_for
from quad_bringup.graph import find_executable
from quad_ga_tuner.episode_task import GRAPH_IDLE_S

OK, WHY = netns.available()
pytestmark = pytest.mark.skipif(not OK, reason=f"no second host here: {WHY}")

CAMPAIGN = ["--pairs", "backstepping+mpc", "--trajectories", "hover", "--conditions",
            "nominal,disturbed", "--seeds", "3", "--duration", "6", "--no-plots"]
SCHEDULER = f"tcp://{netns.ADDR['A']}:8786"
DASK = str(Path(sys.executable).parent / "dask")
TABLES = ("comparison.md", "comparison.json", "episodes.json")


def compare(*args) -> list:
    return [str(find_executable("quad_ga_tuner", "compare")), *CAMPAIGN, *args]


def env() -> dict:
    e = {k: v for k, v in os.environ.items() if k not in ("ROS_STATIC_PEERS",
                                                          "ROS_LOCALHOST_ONLY")}
    return {**e, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def worker(net, host: str, name: str) -> Peer:
    return Peer(net, host, [DASK, "worker", SCHEDULER, "--nthreads", "1", "--name", name,
                            "--no-dashboard"], env())


def nodes_under(pid: int) -> list:
    """Live node processes (executables under <prefix>/lib/quad_*) descending from ``pid``."""
    children: dict = {}
    for d in Path("/proc").iterdir():
        try:
            stat = (d / "stat").read_text().rsplit(")", 1)[1].split()
            children.setdefault(int(stat[1]), []).append((int(d.name), stat[0]))
        except (OSError, ValueError):
            continue
    out, todo = [], [pid]
    while todo:
        for child, state in children.get(todo.pop(), []):
            todo.append(child)
            cmd = Path(f"/proc/{child}/cmdline").read_bytes() if state != "Z" else b""
            if any(b"/lib/quad_" in arg for arg in cmd.split(b"\0")[:2]):   # python, node
                out.append(child)
    return out


def registered(sched: Peer, n: int) -> bool:
    return sum("Register worker" in x for x in sched.lines) >= n


def test_a_campaign_on_a_two_host_cluster_survives_losing_a_worker(tmp_path):
    local = subprocess.run(compare("--workers", "1", "--output-dir", str(tmp_path / "one")),
                           capture_output=True, text=True, timeout=900)
    assert local.returncode == 0, local.stderr[-3000:]
    one = Path(local.stdout.strip())
    with netns.TwoHosts() as net:
        sched = Peer(net, "A", [DASK, "scheduler", "--host", netns.ADDR["A"], "--port",
                                "8786", "--dashboard-address", ":0"], env())
        a = worker(net, "A", "a")
        b = worker(net, "B", "b")
        wait_for(lambda: registered(sched, 2), 120, "two workers registered")
        coord = Peer(net, "A", compare("--scheduler", SCHEDULER, "--output-dir",
                                       str(tmp_path / "two")), env())
        coord.wait("engine: dask scheduler", 60)
        wait_for(lambda: any("(worker b on " in x for x in coord.lines), 300,
                 "an episode flown on host B")
        os.kill(b.proc.pid, signal.SIGKILL)           # B's engine worker, mid-campaign
        wait_for(lambda: coord.proc.poll() is not None, 900, "the campaign's end")
        assert coord.proc.returncode == 0, coord.output()
        two = tmp_path / "two" / next((tmp_path / "two").iterdir()).name
        for f in TABLES:
            assert (two / f).read_bytes() == (one / f).read_bytes(), f
        assert any("(worker a on " in x for x in coord.lines), coord.output()
        wait_for(lambda: not nodes_under(b.proc.pid), 30, "B's nodes to exit with it")
        # A new worker on B; a long campaign; its coordinator killed with SIGKILL.
        b = worker(net, "B", "b2")
        wait_for(lambda: registered(sched, 3), 120, "B's new worker registered")
        coord = Peer(net, "A", compare("--seeds", "50", "--scheduler", SCHEDULER,
                                       "--output-dir", str(tmp_path / "killed")), env())
        wait_for(lambda: nodes_under(a.proc.pid) and nodes_under(b.proc.pid), 300,
                 "graphs on A and on B")
        os.kill(coord.proc.pid, signal.SIGKILL)
        wait_for(lambda: not nodes_under(a.proc.pid) and not nodes_under(b.proc.pid),
                 GRAPH_IDLE_S + 120, "every node on A and B to exit")
        assert a.proc.poll() is None and b.proc.poll() is None    # the workers serve on
        for p in (b, a, sched):
            assert p.stop() is not None, p.output()        # SIGINT ends them

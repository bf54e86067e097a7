"""The comparison campaign on a worker graph of a second host (netns.py: two network
namespaces joined by a veth, discovery over that link only), and a worker lost mid-campaign.

Host B runs ``worker_graph`` (the study's pair) in a ROS domain of its own; the coordinator
on host A runs ``compare`` with one graph of its own (``--workers 1``) and B's
(``--attach``: an engine worker of A's local cluster flies it over DDS), and finds B's pair
from its node names. Once B has flown an episode, B's worker graph is killed (SIGKILL: its
nodes get SIGTERM from the kernel as their parent dies). The episode B was flying is flown
again on A's graph (the engine's retry): the table is whole and equal, byte for byte, to
the table of the same campaign flown on one local graph. (test_cluster_hosts.py: the
engine's scheduler on A, an engine worker on B.)
"""
from __future__ import annotations

import json
import os
import signal
import subprocess

import pytest

import netns
from netns import Peer
from harness import wait_for
from quad_bringup.graph import find_executable, graph_env, pick_domain_id, release_domain_id

OK, WHY = netns.available()
pytestmark = pytest.mark.skipif(not OK, reason=f"no second host here: {WHY}")

CAMPAIGN = ["--pairs", "backstepping+mpc", "--trajectories", "helix", "--conditions",
            "disturbed", "--seeds", "6", "--duration", "7", "--episode-timeout", "15",
            "--no-plots"]


def compare(*args) -> list:
    return [str(find_executable("quad_ga_tuner", "compare")), *CAMPAIGN, *args]


def test_a_campaign_uses_a_second_hosts_graph_and_survives_losing_it(tmp_path):
    domain = pick_domain_id()          # held here: the coordinator's own graph takes another
    try:
        with netns.TwoHosts() as net:
            worker = Peer(net, "B", [str(find_executable("quad_ga_tuner", "worker_graph")),
                                     "--domain-id", str(domain)],
                          net.ros_env("B", graph_env(domain)))
            worker.wait("worker_graph: backstepping+mpc", 30)
            before = net.counters("A")
            coord = Peer(net, "A", compare("--workers", "1", "--attach", str(domain),
                                           "--output-dir", str(tmp_path / "two")),
                         net.ros_env("A", graph_env(domain)))
            coord.wait(f"compare: domain {domain} flies backstepping+mpc", 60)
            # B has flown one episode: lose it in the middle of its next one.
            wait_for(lambda: any(f"domain {domain} (attached)" in x for x in coord.lines), 120,
                     "an episode flown on host B")
            after_one = net.counters("A")
            os.kill(worker.proc.pid, signal.SIGKILL)
            wait_for(lambda: coord.proc.poll() is not None, 300, "the campaign's end")
            assert coord.proc.returncode == 0, coord.output()
            out = tmp_path / "two" / next((tmp_path / "two").iterdir()).name
    finally:
        release_domain_id(domain)
    # B's graph talked to A over the veth (the lockstep traffic of a flown episode)
    assert after_one["rx_bytes"] - before["rx_bytes"] > 100_000
    timing = json.loads((out / "timing.json").read_text())
    episodes = json.loads((out / "episodes.json").read_text())
    assert len(episodes) == 6 and all(r["outcome"] == "finished" for r in episodes.values())
    assert timing["lost_attached_graphs"] == [domain], timing
    by = timing["episodes_per_worker"]
    assert sum(n for k, n in by.items() if f"domain {domain} (attached)" in k) >= 1, by
    assert sum(n for k, n in by.items() if "(attached)" not in k) >= 1, by
    # the same campaign on one local graph: the same table, byte for byte
    local = subprocess.run(compare("--workers", "1", "--output-dir", str(tmp_path / "one")),
                           capture_output=True, text=True, timeout=600)
    assert local.returncode == 0, local.stderr[-3000:]
    one = tmp_path / "one" / next((tmp_path / "one").iterdir()).name
    assert (one / "comparison.json").read_bytes() == (out / "comparison.json").read_bytes()
    assert (one / "comparison.md").read_bytes() == (out / "comparison.md").read_bytes()
    assert (one / "episodes.json").read_bytes() == (out / "episodes.json").read_bytes()

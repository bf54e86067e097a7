"""``compare`` and ``tune`` on the engine (quad_ga_tuner.engine, a Dask local cluster here):
what they write does not depend on the number of engine workers; an engine worker killed
mid-campaign costs no episode; a killed coordinator leaves no node running."""
from __future__ import annotations

import csv
import os
from pathlib import Path
import signal
import subprocess
import threading

import pytest

from harness import wait_for
from quad_bringup.graph import graph_env, pick_domain_id, release_domain_id
from test_coordinators import exe, nodes_logging_under, run

CAMPAIGN = ["--pairs", "backstepping+mpc", "--trajectories", "hover", "--conditions",
            "nominal,disturbed", "--seeds", "2", "--duration", "6", "--no-plots"]
TABLES = ("comparison.md", "comparison.json", "episodes.json")
TUNE = ["--episodes", "4", "--population", "4", "--batch", "2", "--episode-duration", "1.0",
        "--seed", "3"]


def campaign(out: Path, *args) -> Path:
    p = run("compare", *CAMPAIGN, *args, "--output-dir", str(out), timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "dashboard http" in p.stderr and "episodes/min  ETA" in p.stderr, p.stderr
    return Path(p.stdout.strip())


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory) -> Path:
    return campaign(tmp_path_factory.mktemp("one"), "--workers", "1")


def test_the_campaign_table_is_the_same_on_one_and_on_two_engine_workers(tmp_path,
                                                                          one_worker):
    two = campaign(tmp_path, "--workers", "2")
    for f in TABLES:
        assert (two / f).read_bytes() == (one_worker / f).read_bytes(), f


def test_laws_that_integrate_time_fly_the_same_bits_on_a_reused_graph(tmp_path):
    """The SE(3) and PID laws take differences of the step's time (feed-forward rates,
    derivatives): each episode on a long-lived worker graph starts later than the last, so
    unless a law counts time from its episode's start, the same episode flown second on a
    graph differs in its last bits from the one flown first on a fresh graph."""
    args = ["--pairs", "se3+se3,pid+pid", "--trajectories", "hover", "--conditions",
            "nominal", "--seeds", "3", "--duration", "6", "--no-plots", "--tune-episodes",
            "0"]
    tables = {}
    for workers in ("1", "2"):
        out = tmp_path / workers
        p = run("compare", *args, "--workers", workers, "--output-dir", str(out),
                timeout=900)
        assert p.returncode == 0, p.stderr[-3000:]
        tables[workers] = Path(p.stdout.strip())
    for f in TABLES:
        assert (tables["1"] / f).read_bytes() == (tables["2"] / f).read_bytes(), f


def engine_workers_of(out: Path) -> set:
    """The engine worker processes flying under ``out``: the parents of its nodes."""
    out_pids = set()
    for pid in nodes_logging_under(out):
        try:
            out_pids.add(int((Path("/proc") / str(pid) / "stat").read_text()
                             .rsplit(")", 1)[1].split()[1]))
        except OSError:
            pass
    return out_pids


def start(name: str, *args, out: Path):
    domain = pick_domain_id()
    p = subprocess.Popen([exe(name), *args, "--output-dir", str(out)], env=graph_env(domain),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list = []
    threading.Thread(target=lambda: lines.extend(p.stderr), daemon=True).start()
    return p, lines, domain


def test_an_engine_worker_killed_mid_campaign_costs_no_episode(tmp_path, one_worker):
    p, lines, domain = start("compare", *CAMPAIGN, "--workers", "2", out=tmp_path)
    try:
        wait_for(lambda: any(" episodes/min" in x for x in lines), 600, "one episode flown")
        victims = engine_workers_of(tmp_path)
        assert victims, "".join(lines)
        os.kill(min(victims), signal.SIGKILL)
        p.wait(900)
    finally:
        if p.poll() is None:
            p.kill()
        release_domain_id(domain)
    assert p.returncode == 0, "".join(lines)[-3000:]
    run_dir = Path(p.stdout.read().strip())
    for f in TABLES:
        assert (run_dir / f).read_bytes() == (one_worker / f).read_bytes(), f
    wait_for(lambda: not nodes_logging_under(tmp_path), 60, "every node to exit")


def test_a_killed_coordinator_leaves_no_node_running(tmp_path):
    p, lines, domain = start("compare", *CAMPAIGN, "--seeds", "50", "--workers", "2",
                             out=tmp_path)
    try:
        # Each engine worker's graph (composed: one container; separate: four nodes).
        wait_for(lambda: len(engine_workers_of(tmp_path)) == 2, 300,
                 "two engine workers' graphs")
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        wait_for(lambda: not nodes_logging_under(tmp_path), 60,
                 "every node to exit with the coordinator")
    finally:
        if p.poll() is None:
            p.kill()
        release_domain_id(domain)
        for pid in nodes_logging_under(tmp_path):
            os.kill(pid, signal.SIGKILL)


def history(run_dir: Path) -> list:
    """history.csv without what says where and how fast an episode was flown."""
    with open(run_dir / "history.csv") as f:
        return [{k: v for k, v in r.items() if k not in ("worker", "wall_s")}
                for r in csv.DictReader(f)]


def test_the_ga_on_two_engine_workers_equals_the_ga_on_one(tmp_path):
    dirs = []
    for n in (1, 2):
        p = run("tuner", *TUNE, "--workers", str(n), "--output-dir", str(tmp_path / str(n)),
                timeout=900)
        assert p.returncode == 0, p.stderr[-3000:]
        dirs.append(Path(p.stdout.strip()).parent)
    one, two = dirs
    assert (one / "gains.yaml").read_text() == (two / "gains.yaml").read_text()
    assert history(one) == history(two) and len(history(one)) == 4

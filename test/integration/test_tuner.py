"""The GA's episode driver over DDS: scoring, refused gains, a dying node, reproducibility."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

from quad_backstepping.backstepping import PAPER_GAINS
from quad_ga_tuner.episodes import Worker


def test_worker_scores_episodes_and_survives_failures(tmp_path):
    w = Worker(0, episode_duration=2.0, episode_timeout=60.0, log_dir=tmp_path)
    try:
        good = w.evaluate(PAPER_GAINS)
        assert good["status"] == "finished", good
        assert 0.0 < good["total"] < 1000.0
        again = w.evaluate(PAPER_GAINS)        # reset plant + MPC: the same episode again
        assert again["total"] == good["total"]

        refused = w.evaluate([-1.0, 5, 5, 5, 5, 5])
        assert refused["status"] == "failed" and "refused" in refused["reason"]
        assert "k1" in refused["reason"]

        # Kill the backstepping node in the middle of an episode.
        import threading
        box = {}
        th = threading.Thread(target=lambda: box.update(r=w.evaluate(PAPER_GAINS)))
        th.start()
        bs = next(p for p in w.procs if p.name.startswith("quad_backstepping"))
        deadline = time.monotonic() + 30
        while len(w.rec.data["state"]) < 20 and time.monotonic() < deadline:
            time.sleep(0.002)
        bs.proc.send_signal(signal.SIGKILL)
        th.join(120)
        died = box["r"]
        assert died["status"] == "failed" and "died" in died["reason"], died
        assert w.restarts == 1
        back = w.evaluate(PAPER_GAINS)          # the worker restarted its graph
        assert back["status"] == "finished", back["reason"]
        assert back["total"] == good["total"]
    finally:
        w.close()


def run_tuner(out):
    cmd = [sys.executable, "-m", "quad_ga_tuner.tuner_node", "--episodes", "4",
           "--workers", "2", "--population", "4", "--episode-duration", "1.5",
           "--seed", "7", "--output-dir", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return (out / next(out.iterdir()).name)


def test_same_seed_gives_bit_identical_gains_over_the_graph(tmp_path):
    a = run_tuner(tmp_path / "a")
    b = run_tuner(tmp_path / "b")
    ga, gb = (a / "gains.yaml").read_text(), (b / "gains.yaml").read_text()
    assert ga == gb
    assert "k6:" in ga
    for f in ("history.csv", "convergence.png", "summary.json"):
        assert (a / f).stat().st_size > 0


def test_a_worker_attached_to_a_graph_started_elsewhere_scores_it(graph):
    # `./quad tune --attach N`: the graph runs elsewhere (here: the harness's processes in
    # their own domain); the worker only drives its parameter and reset services.
    graph.start_stack(plant={"autostart": "false", "duration": 2.0,
                             "command_timeout": 10.0})
    w = Worker(0, episode_duration=2.0, episode_timeout=60.0, domain=graph.domain,
               spawn=False)
    try:
        first = w.evaluate(PAPER_GAINS)
        assert first["status"] == "finished", first
        assert 0.0 < first["total"] < 1000.0
        assert w.evaluate(PAPER_GAINS)["total"] == first["total"]
        assert w.evaluate([-1.0, 5, 5, 5, 5, 5])["status"] == "failed"
        assert w.procs == [] and w.restarts == 0       # it never started or restarted nodes
    finally:
        w.close()
    assert set(graph.stop().values()) == {0}

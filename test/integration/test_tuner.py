"""The GA's episode driver over DDS: scoring, refused gains, a dying node, reproducibility."""
from __future__ import annotations

import contextlib
import json
from pathlib import Path
import signal
import subprocess
import sys

import pytest

from harness import wait_for
from quad_backstepping.backstepping import PAPER_GAINS
from quad_bringup.graph import graph_env, pick_domain_id, release_domain_id
from quad_ga_tuner.episodes import Worker

TUNER = [sys.executable, "-m", "quad_ga_tuner.tuner_node"]


def tuner(*args, timeout=600) -> subprocess.CompletedProcess:
    """The tuner node run to its end in a ROS domain of its own (its workers pick theirs)."""
    domain = pick_domain_id()
    try:
        return subprocess.run([*TUNER, *args], env=graph_env(domain), capture_output=True,
                              text=True, timeout=timeout)
    finally:
        release_domain_id(domain)


@pytest.mark.parametrize("compose", [True, False], ids=["composed", "separate"])
def test_an_episode_task_scores_on_its_process_graph_and_survives_failures(tmp_path, compose):
    """quad_ga_tuner.episode_task.run, the engine's task, called here as a worker process
    would: one graph for all the process's episodes, reset between them; a node killed
    mid-episode (composed: the container holding it) fails that candidate and the next
    episode gets a new graph."""
    from quad_ga_tuner import episode_task as T
    from quad_ga_tuner.space import GeneSpace
    space = GeneSpace.of("backstepping", "mpc", "position", "tuned")

    def job(gains):
        return T.Job("backstepping", "mpc", duration=2.0, timeout=60.0,
                     gains=tuple(gains), space=space, log_dir=str(tmp_path), compose=compose)
    try:
        good = T.run(job(PAPER_GAINS))
        assert good["status"] == "finished", good
        assert 0.0 < good["total"] < 1000.0
        w = T._GRAPH.worker
        # Nobody watches an episode: its plant draws no markers, unless asked to.
        from visualization_msgs.msg import MarkerArray
        from quad_core.qos import QOS_PUB
        drawn = []
        sub = w.node.create_subscription(MarkerArray, "markers", drawn.append, QOS_PUB)
        wait_for(lambda: sub.get_publisher_count() == 1, 30, "the plant's markers matched")
        again = T.run(job(PAPER_GAINS))        # reset plant + MPC: the same episode again
        assert again["total"] == good["total"] and T._GRAPH.worker is w
        assert drawn == []
        w.set_params({"plant": {"viz_period": 0.1}})     # as `ros2 param set` would
        assert T.run(job(PAPER_GAINS))["total"] == good["total"]
        wait_for(lambda: len(drawn) >= 15, 30, "the episode's markers")   # 2 s at 0.1 s
        w.set_params({"plant": {"viz_period": 0.0}})
        w.node.destroy_subscription(sub)

        refused = T.run(job([-1.0, 5, 5, 5, 5, 5]))
        assert refused["status"] == "failed" and "refused" in refused["reason"]
        assert "k1" in refused["reason"] and T._GRAPH.worker is w

        # Kill the backstepping node's process (composed: the container holding it) in the
        # middle of an episode.
        import threading
        box = {}
        th = threading.Thread(target=lambda: box.update(r=T.run(job(PAPER_GAINS))))
        th.start()
        bs = next(p for p in w.procs if p.name.startswith("quad_backstepping")) \
            if not compose else w.procs[0]
        wait_for(lambda: len(w.rec.data["state"]) >= 20, 30, "an episode under way")
        bs.proc.send_signal(signal.SIGKILL)
        th.join(120)
        died = box["r"]
        assert died["status"] == "failed" and "died" in died["reason"], died
        assert T._GRAPH.worker is None and not any(p.alive() for p in w.procs)
        back = T.run(job(PAPER_GAINS))          # a new graph for the next episode
        assert back["status"] == "finished", back["reason"]
        assert back["total"] == good["total"]
    finally:
        T.close_graph()


def run_tuner(out, *extra):
    p = tuner("--episodes", "4", "--workers", "2", "--population", "4",
              "--episode-duration", "1.5", "--seed", "7", "--output-dir", str(out), *extra)
    assert p.returncode == 0, p.stderr
    return (out / next(out.iterdir()).name)


def test_the_tuner_is_a_node_with_its_settings_as_parameters_and_its_progress_on_a_topic(
        tmp_path):
    """While it runs, /tuner lists its settings (read-only, described) and publishes its
    progress; it ends on its own with exit code 0."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from harness import Graph, double_param, wait_for
    from quad_core.qos import QOS_LATCHED_READER
    from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
    g = Graph(tmp_path / "logs")
    progress = []
    g.node.create_subscription(DiagnosticStatus, "/tuner/progress",
                               lambda m: progress.append({kv.key: kv.value for kv in m.values}),
                               QOS_LATCHED_READER)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "quad_ga_tuner.tuner_node", "--episodes", "2",
           "--workers", "1", "--population", "4", "--episode-duration", "1.0",
           "--output-dir", str(out), "--ros-args", "-p", "seed:=3"]
    p = subprocess.Popen(cmd, env=g.env, stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                         text=True)
    try:
        got = g.call(GetParameters, "/tuner/get_parameters",
                     GetParameters.Request(names=["episodes", "seed", "mode"]))
        assert [v.integer_value for v in got.values[:2]] == [2, 3]
        assert got.values[2].string_value == "per_axis"
        desc = g.call(DescribeParameters, "/tuner/describe_parameters",
                      DescribeParameters.Request(names=["episodes"])).descriptors[0]
        assert desc.read_only and desc.integer_range[0].from_value == 1 and desc.description
        res = g.call(SetParameters, "/tuner/set_parameters",
                     SetParameters.Request(parameters=[double_param("gain_high", 5.0)]))
        assert not res.results[0].successful and "read-only" in res.results[0].reason
        wait_for(lambda: any(m.get("state") == "finished" for m in progress), 300,
                 "the tuner's progress to say finished")
        out_text, err = p.communicate(timeout=60)
        assert p.returncode == 0, err
    finally:
        if p.poll() is None:
            p.kill()
        g.close()
    states = [m["state"] for m in progress]
    assert states[-1] == "finished" and "running" in states
    last = progress[-1]
    assert last["episode"] == "2" and float(last["best_fitness"]) > 0
    assert last["output"] == out_text.strip()


def test_bad_tuner_settings_fail_at_start_with_the_reason():
    for args, why in ((["--mode", "both"], "mode must be per_axis or joint"),
                      (["--ros-args", "-p", "nonsense:=1"], "unknown parameter 'nonsense'"),
                      (["--episodes", "0"], "episodes")):
        p = tuner(*args, timeout=60)
        assert p.returncode == 2, (args, p.stderr)
        assert why in p.stderr and "Traceback" not in p.stderr, (args, p.stderr)


def test_same_seed_gives_bit_identical_gains_over_the_graph(tmp_path):
    """Also across the two ways of running the workers' graphs: composed (the default) and
    one process per node."""
    a = run_tuner(tmp_path / "a")
    b = run_tuner(tmp_path / "b", "--compose", "false")
    ga, gb = (a / "gains.yaml").read_text(), (b / "gains.yaml").read_text()
    assert ga == gb
    assert "k6:" in ga
    for f in ("history.csv", "convergence.png", "summary.json"):
        assert (a / f).stat().st_size > 0


@contextlib.contextmanager
def attached_worker(graph, **plant):
    """A worker attached to the harness's graph (its processes in their own domain, the
    plant waiting for episodes with ``plant``'s parameters), flying 2 s episodes; the
    graph's nodes exit 0 afterwards."""
    graph.start_stack(plant={"autostart": "false", "command_timeout": 10.0, **plant})
    w = Worker(0, episode_duration=2.0, episode_timeout=60.0, domain=graph.domain,
               spawn=False)
    try:
        yield w
    finally:
        w.close()
    assert set(graph.stop().values()) == {0}


def test_a_worker_attached_to_a_graph_started_elsewhere_scores_it(graph):
    # `./quad tune --attach N`: the graph runs elsewhere; the worker only drives its
    # parameter and reset services. The graph was started for 60 s episodes: the worker's
    # episodes are its own 2 s all the same.
    with attached_worker(graph, duration=60.0) as w:
        first = w.evaluate(PAPER_GAINS)
        assert first["status"] == "finished", first
        assert 0.0 < first["total"] < 1000.0
        assert w.evaluate(PAPER_GAINS)["total"] == first["total"]
        assert w.evaluate([-1.0, 5, 5, 5, 5, 5])["status"] == "failed"
        status, table = w.run_episode()
        assert int(status["steps"]) == 200 and len(table) == 201
        assert w.procs == []                            # it never started nodes


def test_an_attached_graph_of_another_control_period_is_broken_not_scored(graph):
    """The worker's recorder keeps and acknowledges the steps on its config's grid: a graph
    stepping at another period cannot fly its episodes, and says so at once."""
    with attached_worker(graph, control_period=0.02) as w:
        r = w.evaluate(PAPER_GAINS)
        assert r["status"] == "failed" and r["broken"], r
        assert "control period is 0.02 s, not 0.01 s as in config tuned" in r["reason"]


def test_ctrl_c_ends_the_tuning_after_the_episode_under_way(tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus
    from harness import Graph, wait_for
    from quad_core.qos import QOS_LATCHED_READER
    g = Graph(tmp_path / "logs")
    progress = []
    g.node.create_subscription(DiagnosticStatus, "/tuner/progress",
                               lambda m: progress.append({kv.key: kv.value for kv in m.values}),
                               QOS_LATCHED_READER)
    p = subprocess.Popen([sys.executable, "-m", "quad_ga_tuner.tuner_node", "--episodes",
                          "1000", "--workers", "1", "--episode-duration", "1.0",
                          "--output-dir", str(tmp_path / "out")], env=g.env,
                         stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: any(int(m.get("episode", 0)) >= 1 for m in progress), 120,
                 "the first episode")
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
        assert p.returncode == 130, err
        assert "Traceback" not in err, err
        wait_for(lambda: progress[-1].get("state") == "interrupted", 10, "'interrupted'")
    finally:
        if p.poll() is None:
            p.kill()
        g.close()


def test_the_ga_tunes_any_loop_and_its_gains_file_flies(tmp_path):
    """The SE(3) attitude loop's declared gains, tuned over the graph; the written file is
    taken by ./quad fly for that node alone."""
    import yaml
    from flights import fly
    out = tmp_path / "out"
    p = tuner("--episodes", "3", "--workers", "1", "--population", "4",
              "--episode-duration", "1.5", "--position", "se3", "--attitude", "se3",
              "--tune", "attitude", "--mode", "joint", "--output-dir", str(out))
    assert p.returncode == 0, p.stderr[-3000:]
    gains = Path(p.stdout.strip())
    data = yaml.safe_load(gains.read_text())
    assert list(data) == ["/**/se3_attitude"]
    params = data["/**/se3_attitude"]["ros__parameters"]
    assert set(params) == {f"k{k}_{a}" for k in "rw" for a in ("roll", "pitch", "yaw")}
    summary = json.loads((gains.parent / "summary.json").read_text())
    assert summary["gains"][0] == "se3_attitude.kr_roll"
    assert summary["baseline_status"] == "finished"
    # Where the episodes' time went, as compare's timing.json says it: the baseline and
    # the 3 candidates, one graph started, the graph's CPU per episode.
    spent = summary["breakdown"]
    assert spent["episodes"] == 4 and spent["graph_starts"] == 1, spent
    assert spent["mean_s"]["flight_s"] > 0.0 and spent["cpu_per_episode_s"]["graph"] > 0.0
    assert 0.0 < spent["busy_share"] <= 1.0
    # The rate is the candidates' own: one worker flies them one after the other, so
    # their time holds their episodes' wall time, and not the baseline (with the graph's
    # start) or the files and the figure written after them.
    import csv
    rows = list(csv.DictReader(open(gains.parent / "history.csv")))
    ga_s = summary["episodes"] * 60.0 / summary["episodes_per_minute"]
    assert ga_s >= sum(float(r["wall_s"]) for r in rows)
    assert ga_s < summary["wall_time_s"] - spent["graph_start_s"]
    f, run, s = fly(tmp_path, "tuned", "--position", "se3", "--attitude", "se3",
                    "--gains", str(gains), "--duration", "3", "--no-plots")
    assert f.returncode == 0, f.stderr[-2000:]
    assert s["gains_file"] == str(gains)
    log = (run / "logs" / "quad_se3_attitude.log").read_text()
    assert "Traceback" not in log


@pytest.mark.parametrize("args, why", [
    (["--position", "se3", "--attitude", "se3", "--tune", "attitude"], "use mode joint"),
    (["--tune", "wheels"], "tune must be position, attitude or both"),
    (["--position", "lqr"], "no position loop 'lqr'"),
])
def test_a_tuning_the_loops_cannot_do_is_refused_at_start(args, why):
    p = tuner(*args, timeout=60)
    assert p.returncode == 2, (args, p.stderr)
    assert why in p.stderr and "Traceback" not in p.stderr, (args, p.stderr)


@pytest.mark.parametrize("compose", [True, False], ids=["composed", "separate"])
def test_an_intruder_on_the_graph_changes_no_tuning_score(tmp_path, compose):
    """A foreign node publishing plausible state, reference, thrust and torque during a
    tuning episode: the episode (its recorder taking only what the fitness reads) is held
    while the intruder is there and scores exactly as the clean one."""
    from quad_ga_tuner import episode_task as T
    from quad_ga_tuner.space import GeneSpace
    from quad_ga_tuner.fitness import RECORDED
    space = GeneSpace.of("backstepping", "mpc", "position", "tuned")
    job = T.Job("backstepping", "mpc", duration=20.0, timeout=120.0, gains=tuple(PAPER_GAINS),
                space=space, log_dir=str(tmp_path), compose=compose)
    intruder = None
    try:
        clean = T.run(job)
        assert clean["status"] == "finished", clean
        w = T._GRAPH.worker
        assert float(w.rec.status["foreign_held_s"]) == 0.0
        assert sorted(w.rec.lockstep_keys) == sorted(k for k in RECORDED if k != "truth")
        ready = tmp_path / "intruder-listens"
        intruder = subprocess.Popen(
            [sys.executable, str(Path(__file__).parent / "tools" / "intruder.py"),
             "--seconds", "1.5", "--ready-file", str(ready), "--max-wait", "120"],
            env=graph_env(w.domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: ready.exists() or intruder.poll() is not None, 60,
                 "the intruder to listen")
        # Its publishers known to the graph before the episode starts: the episode is held
        # from its first step, however fast this machine flies it.
        wait_for(lambda: w.node.count_publishers("/state") == 2 or intruder.poll() is not None,
                 60, "the intruder's publishers discovered")
        hit = T.run(job)                 # the intruder publishes from its first state on
        out, err = intruder.communicate(timeout=120)
        assert intruder.returncode == 0, out + err       # it did publish, mid-episode
        assert T._GRAPH.worker is w
        assert float(w.rec.status["foreign_held_s"]) > 0.0   # held while it was there
        assert hit["status"] == "finished" and hit["total"] == clean["total"], hit["reason"]
    finally:
        if intruder is not None and intruder.poll() is None:
            intruder.kill()
        T.close_graph()

"""The coordinators (``tune``, ``compare``, ``worker_graph``) attacked from outside: run
names that are paths, two runs in the same instant, values that cannot work, ``--attach``
to a domain with and without a graph, kill -9 after a graph restart, a broken environment.
Every case starts the real executables and reads what they leave on disk and in /proc."""
from __future__ import annotations

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import threading

import pytest

from harness import wait_for
from quad_bringup.graph import find_executable, graph_env, pick_domain_id, release_domain_id
from quad_ga_tuner.options import ATTACH_PROBE_S

# Every case that does not fly: a bad option must be refused within this many s.
REFUSAL_TIMEOUT = 60
# A tune that flies a baseline and one 1 s episode on one graph.
SMALL_TUNE = ["--episodes", "1", "--population", "4", "--episode-duration", "1.0"]


def exe(name: str) -> str:
    return str(find_executable("quad_ga_tuner", name))


def run(name: str, *args, env_change=None,
        timeout=REFUSAL_TIMEOUT) -> subprocess.CompletedProcess:
    """``name`` run to its end in a ROS domain of its own (its workers pick theirs), which
    also stands for ``{domain}`` in ``args``; ``env_change``: variables set (None: removed)
    on top of that environment."""
    domain = pick_domain_id()
    env = graph_env(domain)
    for k, v in (env_change or {}).items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    try:
        return subprocess.run([exe(name), *(a.replace("{domain}", str(domain)) for a in args)],
                              env=env, capture_output=True, text=True, timeout=timeout,
                              stdin=subprocess.DEVNULL)
    finally:
        release_domain_id(domain)


def assert_one_line_exit_2(p: subprocess.CompletedProcess, why: str) -> None:
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert why in p.stderr, p.stderr
    assert "Traceback" not in p.stderr, p.stderr
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert len(lines) == 1, p.stderr


def nodes_logging_under(folder: Path) -> list:
    """Pids of live processes whose stdout is a file under ``folder`` (a run's node logs:
    graph.Process sends each node's output to its log file there)."""
    folder = folder.resolve()
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            target = Path(os.readlink(d / "fd" / "1"))
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z" and folder in target.parents:
            out.append(int(d.name))
    return out


def cmdline(pid: int) -> str:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ") \
            .decode(errors="replace")
    except OSError:
        return ""


# -- names are names --------------------------------------------------------------------
@pytest.mark.parametrize("name", ["../../etc/evil", "..", ".hidden", "-rf", "a\nb"])
def test_a_campaign_name_that_is_not_a_name_is_refused_before_anything_is_made(tmp_path,
                                                                               name):
    root = tmp_path / "a" / "b"            # shallow: ../../etc/evil would be tmp_path/etc
    p = run("compare", "--name", name, "--output-dir", str(root))
    assert_one_line_exit_2(p, "--name")
    assert list(tmp_path.iterdir()) == []


# -- two runs in the same instant -------------------------------------------------------
def test_two_tunes_started_together_get_a_run_folder_each(tmp_path):
    domains = [pick_domain_id(), pick_domain_id()]
    try:
        procs = [subprocess.Popen([exe("tuner"), *SMALL_TUNE, "--workers", "1",
                                   "--output-dir", str(tmp_path)], env=graph_env(d),
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for d in domains]
        outs = [p.communicate(timeout=600) for p in procs]
    finally:
        for d in domains:
            release_domain_id(d)
    assert [p.returncode for p in procs] == [0, 0], [e[-2000:] for _, e in outs]
    gains = [Path(o.strip().splitlines()[-1]) for o, _ in outs]
    assert gains[0].parent != gains[1].parent
    assert sorted(tmp_path.iterdir()) == sorted(g.parent for g in gains)
    for g in gains:
        summary = json.loads((g.parent / "summary.json").read_text())
        assert summary["episodes"] == 1 and summary["baseline_status"] == "finished"
        assert "k1:" in g.read_text() and (g.parent / "history.csv").stat().st_size > 0


# -- one validation for the three coordinators -------------------------------------------
@pytest.mark.parametrize("name, args, why", [
    ("tuner", ["--output-dir", "/dev/null/x"],
     "output_dir /dev/null/x: /dev/null is not a folder"),
    ("compare", ["--output-dir", "/dev/null/x"],
     "--output-dir /dev/null/x: /dev/null is not a folder"),
    ("worker_graph", ["--domain-id", "{domain}", "--log-dir", "/dev/null/x"],
     "--log-dir /dev/null/x: /dev/null is not a folder"),
    ("tuner", ["--workers", "100"], "Max: 64"),
    ("compare", ["--workers", "100"], "--workers 100: must be in [0, 64]"),
    ("tuner", ["--episode-timeout", "0"], "episode_timeout out of range Min: 1.0"),
    ("compare", ["--episode-timeout", "0"], "--episode-timeout 0 s: must be in [1, 86400] s"),
    ("compare", ["--duration", "1"], "the errors of helix are taken from t = 5 s on; need "
                                     "--duration > 5"),
    ("compare", ["--trajectories", "hover,step", "--duration", "8"],
     "the errors of step are taken from t = 10 s on"),
    ("tuner", ["--attach", "{domain},x"], "attach: 'x' is not a ROS_DOMAIN_ID (0..232)"),
    ("compare", ["--attach", "{domain},x"], "--attach: 'x' is not a ROS_DOMAIN_ID (0..232)"),
    ("tuner", ["--attach", "{domain},{domain}"], "is listed twice"),
    ("compare", ["--attach", "{domain},{domain}"], "is listed twice"),
    ("tuner", ["--attach", "300"], "attach: '300' is not a ROS_DOMAIN_ID"),
    ("worker_graph", ["--domain-id", "300"], "--domain-id 300: a ROS_DOMAIN_ID is an integer"),
    ("tuner", ["--scheduler", "10.0.0.1:8786"], "scheduler '10.0.0.1:8786': write "
                                                "tcp://HOST:PORT"),
    ("compare", ["--scheduler", "tcp://host:x"], "--scheduler 'tcp://host:x': write "
                                                 "tcp://HOST:PORT"),
    ("compare", ["--scheduler", "tcp://host:8786", "--attach", "{domain}"],
     "--scheduler: attach drives graphs from this machine's local workers"),
    ("tuner", ["--batch", "0"], "batch out of range. Min: 1"),
    ("tuner", ["--estimator", "ukf"], "estimator 'ukf': one of ekf"),
    ("worker_graph", ["--domain-id", "{domain}", "--estimator", "ukf"],
     "--estimator 'ukf': one of ekf"),
])
def test_a_setting_that_cannot_work_is_one_line_and_exit_2_for_every_coordinator(
        tmp_path, name, args, why):
    cwd_out = tmp_path / "runs"
    p = run(name, *args, *([] if "--output-dir" in args or name == "worker_graph"
                           else ["--output-dir", str(cwd_out)]))
    assert_one_line_exit_2(p, why)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["tuner", "compare", "worker_graph"])
@pytest.mark.parametrize("change, why", [
    ({"HOME": None, "ROS_HOME": None, "ROS_LOG_DIR": None}, "HOME is not set"),
    ({"RMW_IMPLEMENTATION": "rmw_nonesuch_cpp"}, "RMW_IMPLEMENTATION 'rmw_nonesuch_cpp' is "
                                                 "not installed"),
    ({"ROS_DOMAIN_ID": "999"}, "ROS_DOMAIN_ID '999'"),
])
def test_an_environment_rclpy_cannot_start_in_is_one_line_exit_2_and_no_folder(
        tmp_path, name, change, why):
    out = tmp_path / "out"
    args = ["--domain-id", "{domain}", "--log-dir", str(out)] if name == "worker_graph" \
        else ["--output-dir", str(out)]
    p = run(name, *args, env_change=change)
    assert_one_line_exit_2(p, f"environment: {why}")
    assert not out.exists()


# -- --attach ----------------------------------------------------------------------------
def test_tune_and_compare_fly_on_one_attached_worker_graph(tmp_path):
    domain = pick_domain_id()
    g = subprocess.Popen([exe("worker_graph"), "--domain-id", str(domain)],
                         env=graph_env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        assert f"backstepping+mpc in ROS_DOMAIN_ID {domain}" in g.stdout.readline()
        t = run("tuner", *SMALL_TUNE, "--workers", "0", "--attach", str(domain),
                "--output-dir", str(tmp_path / "tune"), timeout=300)
        assert t.returncode == 0, t.stderr[-2000:]
        assert f"domains [{domain}]" in t.stderr
        summary = json.loads((Path(t.stdout.strip()).parent / "summary.json").read_text())
        assert summary["baseline_status"] == "finished" and summary["failed_episodes"] == 0
        assert summary["lost_workers"] == [] and summary["baseline_fitness"] < 1000
        c = run("compare", "--pairs", "backstepping+mpc", "--trajectories", "hover",
                "--conditions", "nominal", "--seeds", "1", "--duration", "6",
                "--workers", "0", "--attach", str(domain), "--no-plots",
                "--output-dir", str(tmp_path / "compare"), timeout=300)
        assert c.returncode == 0, c.stderr[-2000:]
        rows = json.loads((Path(c.stdout.strip()) / "comparison.json").read_text())["rows"]
        assert rows[0]["outcomes"] == {"finished": 1}
        assert g.poll() is None
    finally:
        g.send_signal(signal.SIGINT)
        code = g.wait(60)
        release_domain_id(domain)
    assert code == 0, g.stderr.read()


def test_an_attached_worker_graph_on_the_estimator_flies_the_sensors_condition(tmp_path):
    """worker_graph --estimator ekf: compare --workers 0 --attach flies its sensors episode
    on that graph (the estimation errors of the estimate it flew on); a tuning without the
    estimator is refused that graph, and a campaign on the estimator a graph without it."""
    domain, plain = pick_domain_id(), pick_domain_id()
    graphs = [subprocess.Popen([exe("worker_graph"), "--domain-id", str(d), *args],
                               env=graph_env(d), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
              for d, args in ((domain, ["--estimator", "ekf"]), (plain, []))]
    try:
        assert f"backstepping+mpc on the estimator ekf in ROS_DOMAIN_ID {domain}" in \
            graphs[0].stdout.readline()
        assert f"backstepping+mpc in ROS_DOMAIN_ID {plain}" in graphs[1].stdout.readline()
        c = run("compare", "--pairs", "backstepping+mpc", "--trajectories", "hover",
                "--conditions", "sensors", "--seeds", "1", "--duration", "6",
                "--workers", "0", "--attach", str(domain), "--no-plots",
                "--output-dir", str(tmp_path / "compare"), timeout=300)
        assert c.returncode == 0, c.stderr[-2000:]
        assert f"domain {domain} flies backstepping+mpc on the estimator ekf" in c.stderr
        out = Path(c.stdout.strip())
        sensors = json.loads((out / "episodes.json").read_text())[
            "backstepping+mpc/hover/sensors/1"]
        assert sensors["outcome"] == "finished" and sensors["steps"] == 600, sensors
        where = json.loads((out / "timing.json").read_text())["episodes_per_worker"]
        assert [w for w in where if w.endswith(f"domain {domain} (attached)")] == list(where)
        est = [v for k, v in sensors.items() if k.startswith("estimation_max_abs_err_")]
        assert len(est) == 9 and all(0.0 < v < 0.01 for v in est), sensors
        t = run("tuner", *SMALL_TUNE, "--workers", "0", "--attach", str(domain),
                "--output-dir", str(tmp_path / "tune"), timeout=REFUSAL_TIMEOUT)
        assert_one_line_exit_2(t, f"the worker graph in domain {domain} flies "
                                  f"backstepping+mpc on the estimator ekf, not the tuned "
                                  f"backstepping+mpc without an estimator")
        r = run("compare", "--conditions", "sensors", "--workers", "0", "--attach",
                str(plain), "--output-dir", str(tmp_path / "refused"))
        assert_one_line_exit_2(r, "--workers 0: episodes on the estimator ekf fly on "
                                  "spawned graphs or on attached ones started with it")
        assert not (tmp_path / "tune").exists() and not (tmp_path / "refused").exists()
        assert all(g.poll() is None for g in graphs)
    finally:
        for g in graphs:
            g.send_signal(signal.SIGINT)
        codes = [g.wait(60) for g in graphs]
        release_domain_id(domain)
        release_domain_id(plain)
    assert codes == [0, 0], [g.stderr.read()[-2000:] for g in graphs]


def test_a_tuner_drops_an_attached_graph_it_lost_and_flies_its_candidate_again(tmp_path):
    """kill -9 of the attached worker_graph (its nodes follow it) once the tuning runs: its
    engine worker closes, the tuner goes on on its own graph; the lost graph's candidate is
    flown again (the engine's retry), never scored as a penalty."""
    import csv
    domain = pick_domain_id()
    g = subprocess.Popen([exe("worker_graph"), "--domain-id", str(domain)],
                         env=graph_env(domain), stdout=subprocess.PIPE,
                         stderr=subprocess.DEVNULL, text=True)
    me = pick_domain_id()
    try:
        assert f"in ROS_DOMAIN_ID {domain}" in g.stdout.readline()
        t = subprocess.Popen([exe("tuner"), "--episodes", "6", "--population", "4",
                              "--episode-duration", "2.0", "--workers", "1", "--attach",
                              str(domain), "--output-dir", str(tmp_path)], env=graph_env(me),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines: list = []
        reader = threading.Thread(target=lambda: lines.extend(t.stderr), daemon=True)
        reader.start()
        wait_for(lambda: flown(lines) >= 2, 300, "two episodes flown")
        g.send_signal(signal.SIGKILL)
        g.wait(10)
        t.wait(600)                  # stderr is the reader thread's; stdout is one line
        out = t.stdout.read()
        reader.join(30)
    finally:
        for p in (g, locals().get("t")):
            if p is not None and p.poll() is None:
                p.kill()
        release_domain_id(domain)
        release_domain_id(me)
    err = "".join(lines)
    assert t.returncode == 0, err[-3000:]
    run_dir = Path(out.strip()).parent
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["lost_workers"] == [domain] and summary["episodes"] == 6
    with open(run_dir / "history.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and [r["episode"] for r in rows] == [str(i) for i in range(1, 7)]
    attached = [r for r in rows if r["worker"].endswith(f"domain {domain} (attached)")]
    assert attached and all(r["status"] != "failed" for r in attached), rows
    assert not any("lost" in r["reason"] or "not_flown" in r["reason"] for r in rows), rows


@pytest.mark.parametrize("name, args", [
    ("tuner", ["--workers", "0"]),
    ("tuner", ["--workers", "1"]),          # a spawned worker besides: still refused
    ("compare", ["--workers", "0"]),
])
def test_attaching_to_a_domain_without_a_worker_graph_is_refused(tmp_path, name, args):
    empty = pick_domain_id()                 # held by this test: nothing runs in it
    try:
        p = run(name, *args, "--attach", str(empty), "--output-dir", str(tmp_path / "out"),
                timeout=ATTACH_PROBE_S + REFUSAL_TIMEOUT)
    finally:
        release_domain_id(empty)
    assert_one_line_exit_2(p, f"no worker graph in domain {empty} within "
                              f"{ATTACH_PROBE_S:g} s")
    assert not (tmp_path / "out").exists()


# -- nothing left running ------------------------------------------------------------------
def flown(lines: list) -> int:
    """The last episode count of the tuner's progress lines (``  episode    3/1000 ...``)."""
    counts = [int(m.group(1)) for m in map(re.compile(r"^\s+episode\s+(\d+)/").match,
                                           list(lines)) if m]
    return max(counts, default=0)


@pytest.mark.parametrize("compose, processes, victim", [
    ("true", 1, "/lib/quad_bringup/container"), ("false", 4, "/lib/quad_mpc/")],
    ids=["composed", "separate"])
def test_a_killed_tuner_takes_the_new_graph_of_its_engine_worker_with_it(tmp_path, compose,
                                                                        processes, victim):
    """kill -9 of the process of a worker's MPC node (composed, the default: the container
    holding the graph): the engine worker starts a new graph for its next episode; then
    kill -9 of the tuner: every node of the run, the new ones too, exits (the engine's
    worker process ends with the tuner, its nodes with it)."""
    out = tmp_path / "out"
    domain = pick_domain_id()
    p = subprocess.Popen([exe("tuner"), "--episodes", "1000", "--workers", "1",
                          "--episode-duration", "20", "--output-dir", str(out),
                          "--compose", compose],
                         env=graph_env(domain), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    lines: list = []
    reader = threading.Thread(target=lambda: lines.extend(p.stderr), daemon=True)
    reader.start()
    try:
        # (A process just forked has its log as stdout before it runs its executable.)
        wait_for(lambda: out.exists() and len(nodes_logging_under(out)) == processes
                 and any(victim in cmdline(x) for x in nodes_logging_under(out)), 120,
                 "the worker graph's node processes")
        first = set(nodes_logging_under(out))
        mpc = [pid for pid in first if victim in cmdline(pid)]
        assert len(mpc) == 1, [cmdline(x) for x in first]
        os.kill(mpc[0], signal.SIGKILL)
        restarted = wait_for(lambda: (lambda now: len(now) == processes and not now & first
                                      and any(victim in cmdline(x) for x in now)
                                      and now)(set(nodes_logging_under(out))), 120,
                             "a new graph")
        # Up and flying, not just forked: an episode begun after the restart has ended.
        at_restart = flown(lines)
        wait_for(lambda: flown(lines) >= at_restart + 2, 180,
                 "an episode flown on the restarted graph")
        assert set(nodes_logging_under(out)) == restarted
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        wait_for(lambda: not nodes_logging_under(out), 30,
                 "every node of the run to exit with the tuner")
    finally:
        if p.poll() is None:
            p.kill()
        for pid in nodes_logging_under(out) if out.exists() else []:
            os.kill(pid, signal.SIGKILL)
        release_domain_id(domain)
    reader.join(30)
    assert "Traceback" not in "".join(lines), "".join(lines)

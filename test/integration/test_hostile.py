"""The stack attacked from outside, as a careless or hostile user would: CPU hogs beside
it, a foreign node publishing on its topics, kill -9 of the launcher, two launches at once,
garbage on the command line. Every case starts real processes and reads real files."""
from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from flights import cpu_hogs, fly, fly_with_intruder, processes_in_domain
from harness import wait_for
from quad_bringup.graph import graph_env, pick_domain_id, release_domain_id
from quad_bringup.recorder import read_csv

TOOLS = Path(__file__).parent / "tools"


@pytest.fixture(scope="module")
def clean_60s(tmp_path_factory):
    """The reference: a 60 s lockstep flight on a machine with nothing else to do."""
    tmp = tmp_path_factory.mktemp("clean")
    p, run, s = fly(tmp, "clean", "--duration", "60", "--no-plots")
    assert p.returncode == 0, p.stderr
    assert s["record"]["complete"] and s["samples"] == 6001
    return run


def test_a_lockstep_record_under_two_cpu_hogs_is_complete_and_identical(tmp_path, clean_60s):
    with cpu_hogs(2):
        p, run, s = fly(tmp_path, "loaded", "--duration", "60", "--no-plots")
    assert p.returncode == 0, p.stderr
    assert s["exit_status"] == "finished" and s["record"]["complete"], s["record"]
    assert s["record"]["rows"] == 6001
    assert all(n == 6001 for n in s["record"]["mcap_stamps"].values()), s["record"]
    assert (run / "flight.csv").read_bytes() == (clean_60s / "flight.csv").read_bytes()


def test_a_lockstep_table_without_the_mcap_recorder_is_complete_under_two_cpu_hogs(
        tmp_path, clean_60s):
    """--no-record: the flight table's own subscriptions acknowledge and ask for the steps
    they miss (volatile topics give a reader matched late nothing of what went before)."""
    with cpu_hogs(2):
        p, run, s = fly(tmp_path, "loaded", "--duration", "20", "--no-plots", "--no-record")
    assert p.returncode == 0, p.stderr
    assert s["exit_status"] == "finished" and s["record"]["complete"], s["record"]
    assert s["record"]["rows"] == 2001 and not (run / "flight.mcap").exists()
    clean = (clean_60s / "flight.csv").read_bytes().split(b"\n")
    assert (run / "flight.csv").read_bytes().split(b"\n")[:2002] == clean[:2002]


def test_another_pair_under_two_hogs_and_an_intruder_flies_as_it_does_alone(tmp_path):
    """The loops of ./quad fly --position se3 --attitude pid keep the record contract: with
    two CPU hogs beside the graph and a foreign publisher on state, reference, thrust and
    torque for 2 s, the flight is the same pair's unloaded flight, byte for byte."""
    pair = ("--position", "se3", "--attitude", "pid", "--duration", "20")
    p, clean, s = fly(tmp_path, "clean", *pair, "--no-plots")
    assert p.returncode == 0 and s["record"]["complete"], p.stderr[-2000:]
    with cpu_hogs(2):
        code, err, run, s = fly_with_intruder(tmp_path, "attacked", fly_args=pair)
    assert code == 0, err
    assert s["exit_status"] == "finished" and s["record"]["complete"], s["record"]
    assert (s["position_loop"], s["attitude_loop"]) == ("se3", "pid")
    assert "/intruder" in s["record"]["foreign_publishers_seen"]
    assert (run / "flight.csv").read_bytes() == (clean / "flight.csv").read_bytes()


@pytest.mark.parametrize("stamps", ["current", "future", "garbage"])
def test_a_foreign_publisher_changes_nothing_and_is_reported(tmp_path, clean_60s, stamps):
    args = {"current": [], "future": ["--future", "10000"], "garbage": ["--garbage"]}[stamps]
    code, err, run, s = fly_with_intruder(tmp_path, f"intruded_{stamps}", *args)
    assert code == 0, err
    assert s["exit_status"] == "finished" and s["record"]["complete"], s["record"]
    # The flight is the one the graph flies alone, to the byte; the summary's time is the
    # plant's, not the intruder's stamps.
    assert (run / "flight.csv").read_bytes() == (clean_60s / "flight.csv").read_bytes()
    assert s["sim_time_s"] == pytest.approx(60.0) and s["steps"] == 6000
    # ... and the intrusion is reported: who published where, how long the flight was
    # held, how many messages were refused (by the plant and by the recorder).
    seen = s["record"]["foreign_publishers_seen"]
    for topic in ("/state", "/reference", "/thrust", "/torque"):
        assert f"{topic}:" in seen and "/intruder" in seen, seen
    assert s["held_for_foreign_publishers_s"] > 0.5
    assert "foreign publisher" in s["plant_refused"]
    assert set(s["mcap_refused_foreign"]) >= {"/state", "/reference", "/thrust", "/torque"}
    # None of its messages is in the recording.
    with open(run / "flight.mcap", "rb") as f:
        reader = make_reader(f)
        xs = [m for _, ch, m in reader.iter_messages(topics=["/thrust"])]
    from quad_core import wire as W
    assert len({m.log_time for m in xs}) == 6001      # (a re-sent step may repeat one)
    assert all(abs(W.read_wrench(m.data)[1][2] - 30.0) > 1e-9 for m in xs)
    # Every reader of the project reads the recording: the table rebuilt from flight.mcap
    # alone is flight.csv.
    plot = subprocess.run([sys.executable, "-m", "quad_bringup.plots", str(run / "flight.mcap"),
                           "--out", str(tmp_path / "fig")], capture_output=True, text=True,
                          timeout=300)
    assert plot.returncode == 0, plot.stderr
    from quad_bringup.bag import read_table
    from quad_bringup.recorder import write_csv
    write_csv(tmp_path / "rebuilt.csv", read_table(run / "flight.mcap")[0])
    assert (tmp_path / "rebuilt.csv").read_bytes() == (run / "flight.csv").read_bytes()


def test_a_second_worker_graph_in_a_busy_domain_is_refused(tmp_path):
    """Two worker_graph launches in one ROS domain (two users, or one typo): the second
    would be a second publisher on every topic of the first; it is refused with the reason
    and exit 2, and the first serves on."""
    from quad_bringup.graph import find_executable
    from quad_ga_tuner.episodes import graph_pair
    exe = str(find_executable("quad_ga_tuner", "worker_graph"))
    domain = pick_domain_id()
    env = graph_env(domain)
    first = subprocess.Popen([exe, "--domain-id", str(domain), "--position", "se3"], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "se3+mpc" in first.stdout.readline()
        second = subprocess.run([exe, "--domain-id", str(domain)], env=env,
                                capture_output=True, text=True, timeout=60)
        assert second.returncode == 2, second.stderr
        assert f"ROS_DOMAIN_ID {domain} already has a graph (se3+mpc)" in second.stderr
        assert "Traceback" not in second.stderr
        assert graph_pair(domain, timeout=30) == ("se3", "mpc")     # the first serves on
        assert first.poll() is None
    finally:
        first.send_signal(signal.SIGINT)
        code = first.wait(30)
        release_domain_id(domain)
    assert code == 0, first.stderr.read()


def test_two_campaigns_started_together_get_a_folder_and_domains_each_and_agree(tmp_path):
    """Two ./quad compare in the same instant: each picks its own run folder and its own
    ROS domains, and, flying the same options, they write the same table byte for byte."""
    from quad_bringup.graph import find_executable
    cmd = [str(find_executable("quad_ga_tuner", "compare")), "--pairs", "se3+pid",
           "--trajectories", "hover", "--conditions", "disturbed", "--seeds", "2",
           "--duration", "6", "--workers", "1", "--output-dir", str(tmp_path), "--no-plots"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-2000:] for o in outs]
    dirs = [Path(o[0].strip().splitlines()[-1]) for o in outs]
    assert dirs[0] != dirs[1] and sorted(tmp_path.iterdir()) == sorted(dirs)
    tables = [(d / "comparison.json").read_bytes() for d in dirs]
    assert tables[0] == tables[1]
    assert json.loads(tables[0])["rows"][0]["outcomes"] == {"finished": 2}


def test_a_killed_campaign_leaves_no_graph_behind(tmp_path):
    """kill -9 of ./quad compare at a random moment of its episodes: its worker graphs follow
    it (PR_SET_PDEATHSIG), so no node is left running, and no episode was reported flown
    that the run folder does not hold (the tables are written at the end only)."""
    from quad_bringup.graph import find_executable
    mark = f"QUAD_TEST_CAMPAIGN={os.getpid()}-{time.monotonic_ns()}"
    env = dict(os.environ, QUAD_TEST_CAMPAIGN=mark.split("=")[1])
    p = subprocess.Popen([str(find_executable("quad_ga_tuner", "compare")), "--pairs",
                          "backstepping+mpc,se3+se3", "--trajectories", "helix", "--conditions",
                          "nominal", "--seeds", "20", "--duration", "6", "--workers", "2",
                          "--output-dir", str(tmp_path), "--no-plots"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)

    def marked():
        out = []
        for d in Path("/proc").iterdir():
            try:
                if d.name.isdigit() and mark.encode() in (d / "environ").read_bytes():
                    out.append(int(d.name))
            except OSError:
                continue
        return out
    lines: list = []
    import threading
    threading.Thread(target=lambda: lines.extend(p.stderr), daemon=True).start()
    try:
        wait_for(lambda: any("/helix/nominal/" in x for x in list(lines)), 180,
                 "an episode flown")
        time.sleep(random.Random(os.getpid()).uniform(0.0, 3.0))
        assert len(marked()) >= 3        # the coordinator and two graphs (composed: one
                                         # container process each)
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        wait_for(lambda: not marked(), 30, "the worker graphs to exit")
    finally:
        if p.poll() is None:
            p.kill()
    out = next(tmp_path.iterdir())
    assert not (out / "comparison.json").exists() and not (out / "episodes.json").exists()


def test_a_killed_launcher_leaves_a_run_that_recover_and_plot_read(tmp_path):
    domain = pick_domain_id()
    rng = random.Random(os.getpid())
    try:
        env = graph_env(domain)
        p = subprocess.Popen(
            [sys.executable, "-m", "quad_bringup.launcher", "--runs-dir", str(tmp_path), "--name",
             "killed", "--quiet", "--duration", "200", "--no-plots", "--domain-id",
             str(domain)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
        run = tmp_path / "killed"
        wait_for(lambda: (run / "flight.csv").exists()
                 and (run / "flight.csv").stat().st_size > 20_000, 120, "a few steps flown")
        time.sleep(rng.uniform(0.0, 3.0))            # a random moment of the flight
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        # The nodes follow their launcher (PR_SET_PDEATHSIG), so nothing flies on.
        wait_for(lambda: not processes_in_domain(domain), 20, "the nodes to exit")
    finally:
        release_domain_id(domain)
    assert json.loads((run / "summary.json").read_text())["exit_status"] == "running"
    rows_before = len(read_csv(run / "flight.csv"))
    plot = subprocess.run([sys.executable, "-m", "quad_bringup.plots", str(run)],
                          capture_output=True, text=True, timeout=300)
    assert plot.returncode == 0, plot.stderr
    assert "recover:" in plot.stderr                 # it recovered the folder first
    assert list(run.glob("*.png")), plot.stdout
    s = json.loads((run / "summary.json").read_text())
    assert s["exit_status"] == "killed" and s["record"]["complete"] is False
    with open(run / "flight.mcap", "rb") as f:
        summary = make_reader(f).get_summary()      # readable by the mcap library now
    # Everything up to the chunk being filled at the kill (256 KiB, about a simulated second).
    assert summary is not None and summary.statistics.message_count > 0
    assert summary.statistics.message_end_time > 0
    table = read_csv(run / "flight.csv")
    assert len(table) >= rows_before > 0
    k = np.rint(table[:, 0] / 0.01)
    assert np.array_equal(k, np.arange(len(table)))  # every step up to the last, no holes
    again = subprocess.run([sys.executable, "-m", "quad_bringup.recover", str(run)],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and len(read_csv(run / "flight.csv")) == len(table)


def test_two_launches_in_the_same_instant_get_a_run_folder_each(tmp_path):
    procs = [subprocess.Popen([sys.executable, "-m", "quad_bringup.launcher", "--runs-dir",
                               str(tmp_path), "--quiet", "--duration", "2", "--no-plots"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1] for o in outs]
    dirs = [Path(o[0].strip().splitlines()[-1]) for o in outs]
    assert dirs[0] != dirs[1] and sorted(tmp_path.iterdir()) == sorted(dirs)
    for d in dirs:
        s = json.loads((d / "summary.json").read_text())
        assert s["exit_status"] == "finished" and s["samples"] == 201


def _gains(tmp_path, text):
    f = tmp_path / "gains.yaml"
    f.write_text(text)
    return str(f)


BAD_COMMAND_LINES = {
    "set_not_a_number": (["--set", "quad_backstepping.k1=abc"], "k1: expected double"),
    "set_negative_gain": (["--set", "quad_backstepping.k1=-3"], "k1"),
    "set_unknown_parameter": (["--set", "quad_backstepping.k9=1.0"], "no parameter 'k9'"),
    "set_unknown_package": (["--set", "quad_nothing.k1=1.0"], "no node 'quad_nothing'"),
    "set_node_not_in_the_graph": (["--set", "se3_position.kx_x=2.0"],
                                  "no node 'se3_position' in this graph"),
    "set_without_value": (["--set", "quad_backstepping.k1"], "NODE.PARAM=VALUE"),
    "unknown_position_loop": (["--position", "lqr"], "invalid choice: 'lqr'"),
    "se3_gain_refused": (["--position", "se3", "--set", "se3_position.kv_z=0"], "kv"),
    "pid_gains_not_for_this_graph": (["--gains", "@pid"], "no entry for backstepping or mpc"),
    "negative_duration": (["--duration", "-1"], "positive"),
    "gains_negative": (["--gains", "@k1: -3.0"], "k1"),
    "gains_missing": (["--gains", "/nonexistent/gains.yaml"], "does not exist"),
    "gains_without_ros_parameters": (["--gains", "@k1: 20.0"], "ros__parameters"),
    "bad_namespace": (["--namespace", "bad name"], "not a valid ROS 2 namespace"),
    "domain_out_of_range": (["--domain-id", "999"], "--domain-id 999: a ROS_DOMAIN_ID is an integer 0..232"),
    "no_such_config": (["--config", "nosuch"], "no config 'nosuch'"),
    "mpc_horizon_refused": (["--set", "quad_mpc.control_horizon=300"], "control_horizon"),
}


@pytest.mark.parametrize("case", sorted(BAD_COMMAND_LINES))
def test_a_bad_command_line_gets_one_line_exit_2_and_no_run_folder(tmp_path, case):
    args, expect = BAD_COMMAND_LINES[case]
    args = list(args)
    if args[0] == "--gains" and args[1].startswith("@"):
        body = args[1][1:]
        text = (f"/**:\n  ros__parameters:\n    {body}\n" if case == "gains_negative"
                else "/**/pid_position:\n  ros__parameters:\n    kp_xy: 1.0\n"
                if body == "pid" else f"/**:\n  {body}\n")
        args[1] = _gains(tmp_path, text)
    runs = tmp_path / "runs"
    p = subprocess.run([sys.executable, "-m", "quad_bringup.launcher", "--runs-dir", str(runs),
                        *args], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in p.stderr
    assert expect in p.stderr, p.stderr
    assert len(lines) <= 3, p.stderr                # argparse: usage + one error line
    assert not runs.exists() or not any(runs.iterdir())


def test_a_set_value_is_sent_as_the_type_its_node_declares(tmp_path):
    """--set backstepping.k1=16 (an integer for a double parameter) and a list of integers
    for a double array: rcl would read them as integers and the node would refuse to
    start; they go out as 16.0 and [0.0, 0.0, -1.0]."""
    p, run, s = fly(tmp_path, "typed", "--duration", "1", "--no-plots",
                    "--set", "backstepping.k1=16", "--set", "plant.initial_position=[0,0,-1]")
    assert p.returncode == 0, p.stderr[-2000:]
    assert s["exit_status"] == "finished" and set(s["node_exit_codes"].values()) == {0}
    log = (run / "logs" / "quad_backstepping_controller.log").read_text()
    assert "cannot start" not in log


def test_an_unwritable_runs_dir_is_one_line_and_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    p = subprocess.run([sys.executable, "-m", "quad_bringup.launcher", "--runs-dir",
                        str(blocker / "runs"), "--duration", "1"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "cannot write the run folder" in p.stderr, p.stderr


def test_an_existing_run_name_is_refused_and_left_alone(tmp_path):
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "flight.csv").mkdir()      # even a flight.csv that is a folder
    p = subprocess.run([sys.executable, "-m", "quad_bringup.launcher", "--runs-dir",
                        str(tmp_path), "--name", "taken", "--duration", "1"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "exists already" in p.stderr and "Traceback" not in p.stderr
    assert (tmp_path / "taken" / "flight.csv").is_dir()


def test_a_plant_left_alone_exits_after_startup_timeout(tmp_path):
    domain = pick_domain_id()
    try:
        from quad_bringup.graph import Process
        p = Process("quad_sim", "plant", ["-p", "startup_timeout:=1.0"], graph_env(domain),
                    tmp_path)
        code = p.wait(30)
    finally:
        release_domain_id(domain)
    assert code == 3, p.log_tail()
    assert "controllers did not appear within startup_timeout" in p.log_tail()
    assert "Traceback" not in p.log_tail()


def fifo_permitted(priority: int) -> bool:
    """May a process started from here run under SCHED_FIFO (root, CAP_SYS_NICE or
    RLIMIT_RTPRIO)? Asked of a child, as the launcher's nodes are children."""
    code = (f"import os; os.sched_setscheduler(0, os.SCHED_FIFO, "
            f"os.sched_param({priority}))")
    return subprocess.run([sys.executable, "-c", code], capture_output=True,
                          timeout=30).returncode == 0


def failsafe_error_bound(failsafe_steps: int, dt: float, nominal: float) -> float:
    """What ``failsafe_steps`` steps of the onboard failsafe may add to the tracking error of
    the paper helix. A failsafe step flies level at constant altitude (quad_sim.failsafe) for
    one control period dt while the reference accelerates horizontally at a_ref = A w^2 and
    climbs at v_z. T = N dt of it (entries summed: sum T_i^2 <= (sum T_i)^2) leaves at most
    a_ref T^2 / 2 of position and a_ref T of velocity behind, which the position loop
    removes within its settling time (1 s bounds it: the gains are >= 3.6 1/s), so
    a_ref T (T/2 + 1 s) horizontally; vertically v_z T, and 0.5 m/s (T - 1 s) once the
    failsafe's 1 s hold turns into its descent."""
    from quad_trajectory.trajectories import Helix
    h = Helix()
    w = 2.0 * np.pi / h.period
    a_ref = h.radius * w * w
    T = failsafe_steps * dt
    return nominal + a_ref * T * (T / 2 + 1.0) + h.climb_rate * T + 0.5 * max(0.0, T - 1.0)


def test_a_realtime_helix_under_two_cpu_hogs_runs_at_realtime_priority_and_reports_it(tmp_path):
    """What a real-time flight promises on any machine: its nodes run at real-time priority
    where the system permits it and the summary says which they got; every deadline figure
    and failsafe step is reported, consistently with the plant's own count and log. At
    SCHED_FIFO the flight finishes, paced by the wall clock, within the error its failsafe
    steps can explain. Whether a 100 Hz loop of four Python processes keeps every deadline
    beside two CPU hogs depends on the machine: that is measured (the figures are printed),
    not asserted; without the priority even the outcome is (named, and the exit code 1)."""
    from quad_bringup.supervision import REALTIME_FIFO, REALTIME_NICE
    from quad_bringup.verdict import DEADLINE_KEYS
    from quad_core.lockstep import ENDED as FINAL
    with cpu_hogs(2):
        p, run, s = fly(tmp_path, "rt", "--mode", "realtime", "--duration", "40", "--no-plots")
    rt = s["realtime_priority"]
    if fifo_permitted(REALTIME_FIFO):
        assert rt == {"policy": "SCHED_FIFO", "priority": REALTIME_FIFO}, rt
    else:
        assert rt["policy"] == "SCHED_OTHER" and rt["nice"] in (REALTIME_NICE, 0), rt
        assert "SCHED_FIFO" in rt["reason"] and "refused" in rt["reason"], rt
    finished = s["exit_status"] == "finished"
    assert s["exit_status"] in FINAL and (p.returncode == 0) == finished, (p.returncode, s)
    if rt["policy"] == "SCHED_FIFO":
        assert finished, s["message"]
    # The deadline figures: all there, and consistent with the plant's step count. Each
    # step is flown on a controller command (late or not), by the failsafe, or waiting for
    # an episode's first commands.
    d = s["deadlines"]
    for k in DEADLINE_KEYS:
        assert d[k] is not None and d[k] >= 0, d
    assert d["command_latency_ms_p50"] <= d["command_latency_ms_p99"] <= \
        d["command_latency_ms_max"]
    steps, failsafe = s["steps"], s["failsafe_steps"]
    assert d["late_steps"] <= steps - failsafe - d["waiting_steps"]
    assert d["missed_states"] <= steps + 1
    # The failsafe steps the summary reports are the plant's: it logs each entry.
    log = (run / "logs" / "quad_sim_plant.log").read_text()
    entries = log.count("failsafe: no ")
    assert (failsafe == 0) == (entries == 0) and failsafe >= entries, (failsafe, entries)
    assert s["record"]["complete"] and s["record"]["rows"] == steps + 1, s["record"]
    err = bound = math.nan
    if finished:
        assert s["wall_time_s"] >= 39.0                  # paced by the wall clock
        assert steps == round(40.0 / s["control_period_s"])
        # Nominal real-time tracking is within 5 cm after 5 s (docs/faults.md); failsafe
        # steps may add what they can explain.
        bound = failsafe_error_bound(failsafe, s["control_period_s"], 0.05)
        err = max(s["max_abs_err_x"], s["max_abs_err_y"], s["max_abs_err_z"])
        assert err < bound, (err, bound, failsafe)
        if d["late_steps"] == 0 and failsafe == 0:
            # Every step flew the commands for its own state, as in lockstep: the
            # controller's tilt limit holds. A late step flies an older attitude command,
            # which the vehicle may overshoot: reported, not bounded here.
            assert s["max_tilt_deg"] <= 35.0 + 1e-6
    print(f"real time under two CPU hogs: {s['exit_status']}, priority {rt}, failsafe steps "
          f"{failsafe}, max error {err:.4f} m (bound {bound:.4f}), max tilt "
          f"{s['max_tilt_deg']:.2f} deg, deadlines {d}, cpu_s {s['cpu_s']}")


def test_sros2_enforce_fails_closed_on_the_wheels(tmp_path):
    """The PyPI wheels' Fast DDS has no security plugins, so with ROS_SECURITY_STRATEGY
    Enforce a node refuses to start (one line, exit 2) rather than talk unauthenticated.
    SROS2 itself needs a ROS install (docs/faults.md)."""
    keys = tmp_path / "keystore" / "enclaves" / "plant"
    keys.mkdir(parents=True)
    for f in ("identity_ca.cert.pem", "cert.pem", "key.pem", "permissions_ca.cert.pem",
              "governance.p7s", "permissions.p7s"):
        (keys / f).write_text("placeholder\n")
    domain = pick_domain_id()
    try:
        env = graph_env(domain)
        env.update(ROS_SECURITY_ENABLE="true", ROS_SECURITY_STRATEGY="Enforce",
                   ROS_SECURITY_KEYSTORE=str(tmp_path / "keystore"),
                   ROS_SECURITY_ENCLAVE_OVERRIDE="/plant")
        from quad_bringup.graph import find_executable
        p = subprocess.run([str(find_executable("quad_sim", "plant"))], env=env,
                           capture_output=True, text=True, timeout=60)
    finally:
        release_domain_id(domain)
    assert p.returncode == 2, p.stderr
    assert "cannot start" in p.stderr and "security libraries" in p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize("package, executable, args, why", [
    ("quad_sim", "plant", ["-p", "duration:=-5.0"], "Parameter duration out of range"),
    ("quad_mpc", "controller", ["-p", "horizon:=many"], "horizon"),
    ("quad_backstepping", "controller", ["-p", "k1:=-1.0"], "k1"),
    ("quad_trajectory", "reference", ["-p", "trajectory:=spiral"], "trajectory"),
    ("quad_ga_tuner", "tuner", ["-p", "episodes:=0"], "Parameter episodes out of range"),
    ("quad_sim", "plant", ["-r", "__node:=bad name"], "cannot start"),
    ("quad_se3", "position", ["-p", "kx_x:=0.0"], "kx"),
    ("quad_se3", "attitude", ["-p", "torque_max:=[1.0, 2.0]"], "torque_max"),
    ("quad_pid", "position", ["-p", "kp_xy:=-1.0"], "kp_xy"),
    ("quad_pid", "attitude", ["-p", "yaw_weight:=0.0"], "yaw_weight"),
])
def test_a_bad_value_on_the_ros_command_line_is_one_line_and_exit_2(package, executable,
                                                                    args, why):
    """`ros2 run PKG EXE --ros-args -p ...` with a value the node's declaration refuses
    (range, type, its own validation) or a bad name: the reason and exit 2, no traceback
    (not a silent exit 0)."""
    domain = pick_domain_id()
    try:
        from quad_bringup.graph import find_executable
        p = subprocess.run([str(find_executable(package, executable)), "--ros-args", *args],
                           env=graph_env(domain), capture_output=True, text=True, timeout=60)
    finally:
        release_domain_id(domain)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "[FATAL] cannot start" in p.stderr and why in p.stderr, p.stderr
    assert "Traceback" not in p.stderr, p.stderr


def test_a_campaign_name_taken_is_refused_and_left_alone(tmp_path):
    from quad_bringup.graph import find_executable
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "mine").write_text("keep")
    p = subprocess.run([str(find_executable("quad_ga_tuner", "compare")), "--output-dir",
                        str(tmp_path), "--name", "taken"], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and "exists already" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert [x.name for x in (tmp_path / "taken").iterdir()] == ["mine"]


@pytest.mark.parametrize("executable, args, why", [
    ("compare", ["--pairs", "se3"], "POSITION+ATTITUDE"),
    ("compare", ["--pairs", "se3+lqr"], "no attitude loop 'lqr'"),
    ("compare", ["--conditions", "windy"], "unknown condition windy"),
    ("compare", ["--seeds", "0"], "--seeds >= 1"),
    ("compare", ["--attach", "42,x"], "'x' is not a ROS_DOMAIN_ID"),
    ("compare", ["--workers", "0"], "need --workers >= 1 or --attach"),
    ("worker_graph", ["--domain-id", "999"], "--domain-id 999: a ROS_DOMAIN_ID is an integer 0..232"),
    ("worker_graph", ["--domain-id", "5", "--attitude", "lqr"], "invalid choice: 'lqr'"),
    ("worker_graph", [], "--domain-id"),
])
def test_a_bad_campaign_or_worker_command_line_is_one_line_and_exit_2(tmp_path, executable,
                                                                      args, why):
    from quad_bringup.graph import find_executable
    p = subprocess.run([str(find_executable("quad_ga_tuner", executable)), *args,
                        "--output-dir" if executable == "compare" else "--log-dir",
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert why in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert len([x for x in p.stderr.splitlines() if x.strip()]) <= 3, p.stderr
    assert not (tmp_path / "out").exists()


def test_refused_parameter_sets_during_a_flight_cost_no_step(tmp_path):
    """A dozen refused `ros2 param set` calls mid-flight cost no row of the record."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.signals import SignalHandlerOptions
    from harness import double_param
    domain = pick_domain_id()
    ctx = rclpy.Context()
    try:
        env = graph_env(domain)
        p = subprocess.Popen(
            [sys.executable, "-m", "quad_bringup.launcher", "--runs-dir", str(tmp_path), "--name",
             "params", "--quiet", "--duration", "60", "--no-plots", "--domain-id",
             str(domain)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        csv = tmp_path / "params" / "flight.csv"
        wait_for(lambda: csv.exists() and csv.read_text().count("\n") > 10, 120, "flying")
        rclpy.init(context=ctx, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("careless_user", context=ctx)
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        cli = node.create_client(SetParameters, "/backstepping/set_parameters")
        assert cli.wait_for_service(timeout_sec=30)
        refused = 0
        for _ in range(12):
            fut = cli.call_async(SetParameters.Request(parameters=[double_param("k1", -1.0)]))
            ex.spin_until_future_complete(fut, timeout_sec=10)
            if fut.done() and not fut.result().results[0].successful:
                refused += 1
        out, err = p.communicate(timeout=300)
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)
        release_domain_id(domain)
    assert refused == 12
    assert p.returncode == 0, err
    s = json.loads((tmp_path / "params" / "summary.json").read_text())
    assert s["exit_status"] == "finished" and s["record"]["complete"] and s["samples"] == 6001

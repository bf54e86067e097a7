"""`ros2`, quad_ros2cli's wheel-only subset of ros2cli, against real nodes over DDS.

Every command goes through the launcher a user runs (.venv/bin/ros2, or ./quad ros2) as a
subprocess in the graph's own ROS domain. One graph for the module: a real-time plant (so
that state keeps flowing without controllers), the reference (its latched reference_path is
published once, long before any echo joins) and the backstepping controller (parameters).
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
import yaml
from cli import ROS2, Stream, only_with_the_subset, ros2
from harness import Graph, wait_for
from quad_bringup.graph import pick_domain_id, release_domain_id
from rclpy.signals import SignalHandlerOptions

pytestmark = only_with_the_subset

ROOT = Path(__file__).resolve().parents[2]


def listing(env, *args, expect=(), attempts: int = 4) -> list:
    """The lines of a list verb once they include ``expect``. Each call is a new participant
    that discovers the graph for ``--spin-time`` (3 s) and prints what it has seen, as
    ros2cli does without a daemon; a late discovery answer costs one more call."""
    for _ in range(attempts):
        res = ros2(env, *args)
        assert res.returncode == 0, res.stderr
        lines = res.stdout.splitlines()
        if set(expect) <= set(lines):
            break
    return lines


def documents(text: str) -> list:
    """The YAML documents of an echo ('---' after each message)."""
    return [d for d in yaml.safe_load_all(text) if d is not None]


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp("ros2_cli") / "logs")
    try:
        g.start("quad_sim", "plant", {"mode": "realtime", "duration": 0.0,
                                      "control_period": 0.02})
        g.start("quad_trajectory", "reference")
        g.start("quad_backstepping", "controller")
        n = g.node
        wait_for(lambda: n.count_publishers("state") and n.count_publishers("reference_path")
                 and ("backstepping", "/") in n.get_node_names_and_namespaces(), 60,
                 "plant, reference and backstepping in the graph")
        yield g
        codes = g.stop()
        assert all(c == 0 for c in codes.values()), codes
    except BaseException:
        print(g.logs())
        raise
    finally:
        g.close()


# -- no graph needed --------------------------------------------------------------------
def test_help_says_what_it_is(tmp_path):
    for args in (["--help"], ["-h"], []):
        res = ros2(None, *args)
        assert res.returncode == 0, res.stderr
        out = res.stdout
        assert "wheel-only subset of ros2cli (package quad_ros2cli)" in out
        assert "ros2cli takes precedence" in out
        for verb in ("run", "topic", "param", "node", "service", "echo", "hz", "dump"):
            assert verb in out
    for cmd in ("topic", "param", "node", "service", "run"):
        res = ros2(None, cmd, "--help")
        assert res.returncode == 0 and "wheel-only subset" in res.stdout, res
    res = ros2(None, "topic", "echo", "--help")
    for opt in ("--once", "--field", "--qos-reliability", "--qos-durability", "--no-arr",
                "--truncate-length"):
        assert opt in res.stdout
    # The convenience entry point runs set-up (done already here), then the same CLI.
    res = subprocess.run([str(ROOT / "quad"), "ros2", "--help"], capture_output=True,
                         text=True, timeout=600, check=False)
    assert res.returncode == 0 and "wheel-only subset" in res.stdout, res.stderr


def test_usage_errors_exit_2_with_usage_and_no_traceback():
    for args in (["bogus"], ["topic", "echo"], ["topic", "frobnicate"],
                 ["param", "set", "/backstepping", "k1"], ["run"],
                 ["topic", "hz", "/state", "--window", "-3"]):
        res = ros2(None, *args)
        assert res.returncode == 2, (args, res)
        assert "usage: ros2" in res.stderr, (args, res.stderr)


def test_launcher_sources_the_workspace_when_only_the_venv_is_activated():
    # Only `source .venv/bin/activate`: no AMENT_PREFIX_PATH, no PYTHONPATH to install/.
    env = {"HOME": str(Path.home()), "PATH": f"{ROS2.parent}:/usr/bin:/bin",
           "VIRTUAL_ENV": sys.prefix}
    res = ros2(env, "run", "quad_sim", "no_such_executable")
    assert res.returncode == 1 and res.stderr.strip() == "No executable found", res
    res = ros2(env, "run", "no_such_package", "plant")
    assert res.returncode == 1
    assert res.stderr.strip() == "Package 'no_such_package' not found", res


def test_a_real_ros2_later_on_path_takes_precedence(tmp_path):
    fake = tmp_path / "ros2"
    fake.write_text('#!/bin/sh\necho "real ros2cli: $*"\n')
    fake.chmod(0o755)
    env = {"HOME": str(Path.home()), "PATH": f"{ROS2.parent}:/usr/bin:/bin:{tmp_path}"}
    res = ros2(env, "topic", "list", "-t")
    assert res.returncode == 0 and res.stdout == "real ros2cli: topic list -t\n", res


# -- against the graph ------------------------------------------------------------------
def test_echo_once_state_prints_odometry_yaml(stack):
    res = ros2(stack.env, "topic", "echo", "--once", "/state")
    assert res.returncode == 0, res.stderr
    assert res.stdout.endswith("---\n")
    (msg,) = documents(res.stdout)
    # rosidl_runtime_py's layout: the fields in message order, nested mappings.
    assert list(msg) == ["header", "child_frame_id", "pose", "twist"]
    assert list(msg["header"]) == ["stamp", "frame_id"]
    assert set(msg["header"]["stamp"]) == {"sec", "nanosec"}
    assert msg["header"]["frame_id"] == "world" and msg["child_frame_id"] == "base_link"
    assert list(msg["pose"]["pose"]) == ["position", "orientation"]
    assert list(msg["pose"]["pose"]["orientation"]) == ["x", "y", "z", "w"]
    cov = msg["pose"]["covariance"]
    assert len(cov) == 36 and all(isinstance(v, float) for v in cov)
    assert list(msg["twist"]["twist"]) == ["linear", "angular"]

    res = ros2(stack.env, "topic", "echo", "/state", "--once", "--field", "pose.pose.position")
    assert res.returncode == 0, res.stderr
    (pos,) = documents(res.stdout)
    assert list(pos) == ["x", "y", "z"] and all(isinstance(v, float) for v in pos.values())

    res = ros2(stack.env, "topic", "echo", "/state", "--once", "--field", "pose.nope")
    assert res.returncode == 1 and "Invalid field 'pose.nope'" in res.stderr, res


def test_echo_once_of_a_lockstep_topic_is_the_current_message_without_warnings(stack):
    """The lockstep topics are volatile: a late echo gets the message of now, not the oldest
    of a history (and no 'A message was lost' for samples it was never meant to get)."""
    from nav_msgs.msg import Odometry
    from quad_core import wire as W
    from quad_core.qos import QOS_LOCKSTEP
    newest = []
    sub = stack.node.create_subscription(
        Odometry, "state", lambda b: newest.append(W.decode_state(b)[0]), QOS_LOCKSTEP,
        raw=True)
    try:
        wait_for(lambda: newest, 30, "the probe's first state")
        before = newest[-1]
        res = ros2(stack.env, "topic", "echo", "--once", "/state")
        after = newest[-1]
    finally:
        stack.node.destroy_subscription(sub)
    assert res.returncode == 0, res.stderr
    assert "lost" not in res.stdout + res.stderr, res.stdout + res.stderr
    (msg,) = documents(res.stdout)
    st = msg["header"]["stamp"]
    ns = st["sec"] * 1_000_000_000 + st["nanosec"]
    assert before <= ns <= after, (before, ns, after)


def test_latched_topics_reach_a_late_echo(stack):
    # reference_path was published once, on the reference's first tick, long ago.
    res = ros2(stack.env, "topic", "echo", "--once", "/reference_path")
    assert res.returncode == 0, res.stderr
    (path,) = documents(res.stdout)
    assert path["header"]["frame_id"] == "world"
    # 401 poses, truncated as ros2cli does: the first 128 and '...'.
    assert len(path["poses"]) == 129 and path["poses"][-1] == "..."
    assert path["poses"][0]["pose"]["position"] == {"x": 2.0, "y": 0.0, "z": 2.0}
    res = ros2(stack.env, "topic", "echo", "--once", "/reference_path", "--no-arr")
    (path,) = documents(res.stdout)
    assert path["poses"] == "<sequence type: geometry_msgs/msg/PoseStamped, length: 401>"
    res = ros2(stack.env, "topic", "echo", "--once", "/status")
    (status,) = documents(res.stdout)
    assert status["name"] == "/plant"
    assert {"key": "outcome", "value": "running"} in status["values"]


def test_echo_and_hz_stop_quietly_on_sigint(stack):
    hz = Stream(stack.env, "topic", "hz", "/state", "--window", "20")
    echo = Stream(stack.env, "topic", "echo", "/state", "--field", "header.stamp")
    try:
        report = re.compile(r"average rate: (\d+\.\d{3})\n\tmin: \d+\.\d{3}s max: \d+\.\d{3}s "
                            r"std dev: \d+\.\d{5}s window: (\d+)\n")
        m = wait_for(lambda: report.search(hz.text()), 60, "a rate report from topic hz")
        assert float(m.group(1)) > 0.0 and 0 < int(m.group(2)) <= 20
        wait_for(lambda: echo.text().count("---\n") >= 2, 60, "two messages from topic echo")
        for s in (hz, echo):
            code, err = s.interrupt()
            assert code == 0 and "Traceback" not in err, err
        assert {"sec", "nanosec"} == set(documents(echo.text())[0])
    finally:
        hz.kill()
        echo.kill()


def test_topic_and_service_lists(stack):
    topics = ("/state [nav_msgs/msg/Odometry]", "/clock [rosgraph_msgs/msg/Clock]",
              "/reference_path [nav_msgs/msg/Path]",
              "/status [diagnostic_msgs/msg/DiagnosticStatus]")
    lines = listing(stack.env, "topic", "list", "-t", expect=topics)
    assert lines == sorted(lines)
    for line in topics:
        assert line in lines
    services = listing(stack.env, "service", "list",
                       expect=("/plant/reset", "/backstepping/set_parameters"))
    assert "/plant/reset" in services and "/backstepping/set_parameters" in services
    typed = listing(stack.env, "service", "list", "-t",
                    expect=("/plant/reset [std_srvs/srv/Trigger]",))
    assert "/plant/reset [std_srvs/srv/Trigger]" in typed


def test_param_set_get_refuse_and_dump(stack, tmp_path):
    env = stack.env
    res = ros2(env, "param", "list", "/backstepping")
    assert res.returncode == 0, res.stderr
    assert {"  k1", "  k6", "  max_tilt_deg"} <= set(res.stdout.splitlines())

    res = ros2(env, "param", "set", "/backstepping", "k1", "20.0")
    assert (res.returncode, res.stdout) == (0, "Set parameter successful\n"), res
    res = ros2(env, "param", "get", "/backstepping", "k1")
    assert (res.returncode, res.stdout) == (0, "Double value is: 20.0\n"), res

    res = ros2(env, "param", "set", "/backstepping", "k1", "-1.0")
    assert res.stderr.startswith("Setting parameter failed: "), res
    reason = res.stderr.removeprefix("Setting parameter failed: ")
    assert "k1" in reason and "range" in reason, reason          # names the constraint
    res = ros2(env, "param", "get", "/backstepping", "k1")
    assert res.stdout == "Double value is: 20.0\n", res            # unchanged
    res = ros2(env, "param", "set", "/backstepping", "k2", "fast")   # a string: wrong type
    assert res.stderr.startswith("Setting parameter failed: "), res
    res = ros2(env, "param", "get", "/plant", "initial_position")
    assert res.stdout == "Double values are: array('d', [0.0, 0.0, -1.0])\n", res

    res = ros2(env, "param", "dump", "/backstepping")
    assert res.returncode == 0, res.stderr
    dumped = yaml.safe_load(res.stdout)
    assert list(dumped) == ["/backstepping"] and list(dumped["/backstepping"]) \
        == ["ros__parameters"]
    params = dumped["/backstepping"]["ros__parameters"]
    assert params["k1"] == 20.0 and params["k2"] == 3.652 and params["use_sim_time"] is True
    # It loads as a params file: a node of that name, in a domain of its own, gets it all.
    file = tmp_path / "backstepping.yaml"
    file.write_text(res.stdout)
    domain = pick_domain_id()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, args=["--ros-args", "--params-file", str(file)],
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("backstepping", context=ctx,
                                 automatically_declare_parameters_from_overrides=True)
        loaded = {k: node.get_parameter(k).value for k in params}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
        release_domain_id(domain)
    assert loaded == params


def test_run_starts_a_plant_that_node_list_shows_and_sigint_stops(stack):
    run = Stream(stack.env, "run", "quad_sim", "plant", "--ros-args", "-r", "__ns:=/cli_run")
    try:
        wait_for(lambda: ("plant", "/cli_run") in stack.node.get_node_names_and_namespaces(),
                 60, "the plant started by ros2 run")
        want = ("/cli_run/plant", "/plant", "/reference", "/backstepping")
        nodes = listing(stack.env, "node", "list", expect=want)
        assert {"/cli_run/plant", "/plant", "/reference", "/backstepping"} <= set(nodes)
        assert nodes == sorted(nodes) and not any(n.split("/")[-1].startswith("_")
                                                  for n in nodes)
        code, err = run.interrupt()
        assert code == 0, err
    finally:
        run.kill()


def test_unknown_topic_node_and_parameter_fail_clearly(stack):
    env = stack.env
    res = ros2(env, "topic", "echo", "/no_such_topic", "--spin-time", "1")
    assert res.returncode == 1
    assert res.stderr.strip() == "Could not determine the type for the passed topic", res
    for verb in (["get", "/no_such_node", "k1"], ["set", "/no_such_node", "k1", "1.0"],
                 ["dump", "/no_such_node"], ["list", "/no_such_node"]):
        res = ros2(env, "param", *verb, "--timeout", "1")
        assert res.returncode == 1 and res.stderr.strip() == "Node not found", (verb, res)
    res = ros2(env, "param", "get", "/backstepping", "no_such_parameter")
    assert res.returncode == 1 and res.stderr.strip() == "Parameter not set", res


def test_param_set_k1_changes_the_next_flight(graph):
    """`ros2 param set /backstepping k1 20.0` between two lockstep episodes changes the
    flight; a refused `k1 -1.0` changes nothing (bit-identical episode)."""
    import numpy as np
    from quad_bringup.metrics import IDX
    from quad_bringup.recorder import FlightRecorder
    from std_srvs.srv import Trigger

    rec = FlightRecorder(graph.node)
    graph.start_stack(plant={"duration": 3.0, "autostart": "false"})
    wait_for(rec.connected, 60, "recorder connected")

    def episode(n: int) -> np.ndarray:
        rec.clear()
        assert graph.call(Trigger, "/mpc/reset", Trigger.Request()).success
        assert graph.call(Trigger, "/plant/reset", Trigger.Request()).success
        wait_for(lambda: rec.status.get("episode") == str(n)
                 and rec.status.get("outcome") == "finished", 60, f"episode {n}")
        end = int(round(float(rec.status["sim_time"]) * 1e9))
        # Volatile topics: steps the probe's readers were matched too late for are asked
        # again from their publishers, as the launcher's recorder does.
        wait_for(lambda: rec.episode_starts and not rec.repair(
            max(rec.episode_starts), end, 10_000_000), 30, f"every message of episode {n}")
        return rec.table()

    before = episode(1)
    refused = ros2(graph.env, "param", "set", "/backstepping", "k1", "-1.0")
    assert "Setting parameter failed" in refused.stdout + refused.stderr
    same = episode(2)
    assert ros2(graph.env, "param", "set", "/backstepping", "k1", "20.0").stdout.strip() \
        == "Set parameter successful"
    after = episode(3)
    assert set(graph.stop().values()) == {0}

    assert len(before) == len(same) == len(after) == 301
    np.testing.assert_array_equal(before, same)        # the refused set changed nothing
    # k1, the z position gain, changes the climb from -1 m to the helix (measured: the
    # two flights part by 8 cm in z; x and y move too, coupled through the thrust limit).
    z = IDX["z"]
    assert np.abs(after[:, z] - before[:, z]).max() > 0.01

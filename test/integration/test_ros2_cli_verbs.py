"""`ros2` node info, topic info / bw / list -v, param describe / load, service type / call,
pkg and interface verbs of quad_ros2cli, against real nodes over DDS.

Every command goes through the launcher a user runs (.venv/bin/ros2) as a subprocess in
the graph's own ROS domain. One graph for the module: a real-time plant (state keeps
flowing without controllers), the backstepping controller (parameters) and the MPC
(its ~/reset service). The expected texts are ros2cli's (jazzy) formats, checked against
what the test's own probe node reads from the graph.
"""
from __future__ import annotations

import re

import pytest
import yaml
from cli import Stream, only_with_the_subset, ros2
from harness import Graph, wait_for

pytestmark = only_with_the_subset


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp("ros2_cli_verbs") / "logs")
    try:
        g.start("quad_sim", "plant", {"mode": "realtime", "duration": 0.0,
                                      "control_period": 0.02})
        g.start("quad_backstepping", "controller")
        g.start("quad_mpc", "controller")
        n = g.node
        wait_for(lambda: n.count_publishers("state") and n.count_subscribers("state") >= 2
                 and {("backstepping", "/"), ("mpc", "/")}
                 <= set(n.get_node_names_and_namespaces()), 60,
                 "plant, backstepping and mpc in the graph")
        yield g
        codes = g.stop()
        assert all(c == 0 for c in codes.values()), codes
    except BaseException:
        print(g.logs())
        raise
    finally:
        g.close()


def blocks(text: str) -> list:
    """The blank-line separated blocks of a verbose info, each as its list of lines."""
    return [b.split("\n") for b in text.rstrip("\n").split("\n\n")]


# -- no graph needed --------------------------------------------------------------------
def test_pkg_list_and_executables():
    res = ros2(None, "pkg", "list")
    assert res.returncode == 0, res.stderr
    names = res.stdout.splitlines()
    assert names == sorted(names) and {"quad_sim", "nav_msgs", "quad_ros2cli"} <= set(names)
    res = ros2(None, "pkg", "executables", "quad_sim")
    assert (res.returncode, res.stdout) == (0, "quad_sim plant\n"), res
    res = ros2(None, "pkg", "executables")
    assert {"quad_sim plant", "quad_mpc controller", "quad_bringup fly"} \
        <= set(res.stdout.splitlines())
    res = ros2(None, "pkg", "executables", "no_such_package")
    assert (res.returncode, res.stderr) == (1, "Package 'no_such_package' not found\n"), res


def test_interface_show_odometry():
    # The text itself is checked against jazzy's in src/quad_ros2cli/test/test_verbs.py.
    from quad_ros2cli.interface import show_lines
    expected = "".join(line + "\n" for line in show_lines("nav_msgs/msg/Odometry", True, False))
    res = ros2(None, "interface", "show", "nav_msgs/msg/Odometry")
    assert (res.returncode, res.stdout) == (0, expected), res
    assert res.stdout.startswith("# This represents an estimate of a position")
    res = ros2(None, "interface", "show", "std_srvs/srv/Trigger")
    assert res.stdout == ("---\nbool success   # indicate successful run of triggered service\n"
                          "string message # informational, e.g. for error messages\n"), res
    res = ros2(None, "interface", "show", "nav_msgs/Odometry")
    assert res.returncode == 1 and res.stderr == (
        "Invalid name 'nav_msgs/Odometry'. Expected three parts separated by '/'\n"), res
    res = ros2(None, "interface", "show", "no_pkg/msg/X")
    assert (res.returncode, res.stderr) == (1, "Unknown package 'no_pkg'\n"), res


def test_usage_errors_of_the_new_verbs_exit_2():
    for args in (["node", "info"], ["topic", "bw", "/state", "--window", "0"],
                 ["param", "describe", "/backstepping"], ["service", "call", "/mpc/reset"],
                 ["interface", "show"], ["pkg", "executables", "a", "b"]):
        res = ros2(None, *args)
        assert res.returncode == 2 and "usage: ros2" in res.stderr, (args, res)


# -- against the graph ------------------------------------------------------------------
def test_node_info_plant(stack):
    res = ros2(stack.env, "node", "info", "/plant")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.split("\n")
    assert lines[0] == "/plant" and res.stdout.endswith("\n")
    headers = [line for line in lines if line.startswith("  ") and not line.startswith("    ")]
    assert headers == ["  Subscribers:", "  Publishers:", "  Service Servers:",
                       "  Service Clients:", "  Action Servers:", "  Action Clients:"]
    # Each section is its entries, or one empty line when it has none (ros2node's print).
    sections, current = {}, None
    for line in lines[1:-1]:
        if line in headers:
            current = sections.setdefault(line.strip(" :"), [])
        else:
            current.append(line)
    for title, entries in sections.items():
        assert entries == [""] or all(re.fullmatch(r"    /\S+: \S+(, \S+)*", e)
                                      for e in entries), (title, entries)
    pubs = dict(e.strip().split(": ") for e in sections["Publishers"] if e)
    assert pubs["/state"] == "nav_msgs/msg/Odometry"
    assert pubs["/status"] == "diagnostic_msgs/msg/DiagnosticStatus"
    servers = dict(e.strip().split(": ") for e in sections["Service Servers"] if e)
    assert servers["/plant/reset"] == "std_srvs/srv/Trigger"
    assert servers["/plant/set_parameters"] == "rcl_interfaces/srv/SetParameters"
    assert sections["Action Servers"] == [""] and sections["Action Clients"] == [""]
    # The same lists as the probe node reads for /plant.
    want = stack.node.get_publisher_names_and_types_by_node("plant", "/")
    assert set(pubs) == {n for n, _ in want if "/_" not in n}

    res = ros2(stack.env, "node", "info", "plant", "--spin-time", "1")
    assert (res.returncode, res.stderr) == (1, "Unable to find node 'plant'\n"), res


def test_topic_info_verbose_state(stack):
    res = ros2(stack.env, "topic", "info", "/state")
    assert res.returncode == 0, res.stderr
    m = re.fullmatch(r"Type: nav_msgs/msg/Odometry\nPublisher count: 1\n"
                     r"Subscription count: (\d+)\n", res.stdout)
    assert m and int(m.group(1)) >= 2, res.stdout

    res = ros2(stack.env, "topic", "info", "/state", "-v")
    assert res.returncode == 0, res.stderr
    assert res.stdout.endswith("\n\n")
    b = blocks(res.stdout)
    assert b[0] == ["Type: nav_msgs/msg/Odometry"] and b[1] == ["Publisher count: 1"]
    n_sub = int(re.fullmatch(r"Subscription count: (\d+)", b[3][0]).group(1))
    assert len(b) == 4 + n_sub and b[3] == [f"Subscription count: {n_sub}"]
    labels = ["Node name", "Node namespace", "Topic type", "Topic type hash", "Endpoint type",
              "GID", "QoS profile", "  Reliability", "  History (Depth)", "  Durability",
              "  Lifespan", "  Deadline", "  Liveliness", "  Liveliness lease duration"]
    for block, kind in [(b[2], "PUBLISHER")] + [(x, "SUBSCRIPTION") for x in b[4:]]:
        fields = dict(line.split(":", 1) for line in block)
        assert list(fields) == labels, block
        assert fields["Topic type"] == " nav_msgs/msg/Odometry"
        assert re.fullmatch(r" RIHS01_[0-9a-f]{64}", fields["Topic type hash"])
        assert fields["Endpoint type"] == " " + kind
        assert re.fullmatch(r" [0-9a-f]{2}(\.[0-9a-f]{2})+", fields["GID"])
        assert fields["QoS profile"] == ""
        assert fields["  Reliability"] in (" RELIABLE", " BEST_EFFORT")
        assert re.fullmatch(r" KEEP_LAST \(\d+\)| KEEP_ALL| UNKNOWN", fields["  History (Depth)"])
    assert dict(line.split(": ") for line in b[2][:2]) == {"Node name": "plant",
                                                           "Node namespace": "/"}
    subscribers = {x[0].removeprefix("Node name: ") for x in b[4:]}
    assert {"backstepping", "mpc"} <= subscribers

    res = ros2(stack.env, "topic", "info", "/no_such_topic", "--spin-time", "1")
    assert (res.returncode, res.stderr) == (1, "Unknown topic '/no_such_topic'\n"), res


def test_topic_list_verbose(stack):
    want = " * /state [nav_msgs/msg/Odometry] 1 publisher"
    for _ in range(4):      # a late discovery answer costs one more call
        res = ros2(stack.env, "topic", "list", "-v")
        assert res.returncode == 0, res.stderr
        lines = res.stdout.split("\n")
        if want in lines:
            break
    assert lines[:2] == ["", "Published topics:"] and lines[-1] == ""
    split = lines.index("Subscribed topics:")
    assert lines[split - 1] == "" and want in lines[2:split - 1]
    for line in lines[2:split - 1] + lines[split + 1:-1]:
        m = re.fullmatch(r" \* /\S+ \[[^\]]+\] (\d+) (publisher|subscriber)(s?)", line)
        assert m and (m.group(3) == "s") == (int(m.group(1)) > 1), line
    subs = [line for line in lines[split + 1:] if line.startswith(" * /state ")]
    assert len(subs) == 1 and subs[0].endswith(" subscribers"), subs


def test_topic_bw_state(stack):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header
    # Every /state message has the same size: the plant's frame ids, fixed-size fields.
    size = len(serialize_message(Odometry(header=Header(frame_id="world"),
                                          child_frame_id="base_link")))
    bw = Stream(stack.env, "topic", "bw", "/state", "--window", "20")
    report = re.compile(r"(\d+(?:\.\d\d)?) (B|KB|MB)/s from (\d+) messages\n"
                        r"\tMessage size mean: (\S+ \S+) min: (\S+ \S+) max: (\S+ \S+)\n")
    try:
        full = wait_for(lambda: [m for m in report.finditer(bw.text()) if m.group(3) == "20"],
                        60, "a bw report over a full window of 20 messages")
        code, err = bw.interrupt()
        assert code == 0 and "Traceback" not in err, err
    finally:
        bw.kill()
    text = bw.text()
    assert text.startswith("Subscribed to [/state]\n"), text
    for m in report.finditer(text):
        assert 2 <= int(m.group(3)) <= 20 and float(m.group(1)) > 0
        unit = m.group(2)
        scale = {"B": 1, "KB": 1000, "MB": 1e6}[unit]
        expect = f"{size:.0f} B" if unit == "B" else f"{size / scale:.2f} {unit}"
        assert m.group(4) == m.group(5) == m.group(6) == expect, (m.group(0), size)
    assert full


def test_param_describe_k1(stack):
    from rcl_interfaces.srv import DescribeParameters
    (d,) = stack.call(DescribeParameters, "/backstepping/describe_parameters",
                      DescribeParameters.Request(names=["k1"])).descriptors
    expect = ["Parameter name: k1", "  Type: double"]
    if d.description:
        expect.append(f"  Description: {d.description}")
    expect.append("  Constraints:")
    if d.floating_point_range:
        r = d.floating_point_range[0]
        expect += [f"    Min value: {r.from_value}", f"    Max value: {r.to_value}"]
    res = ros2(stack.env, "param", "describe", "/backstepping", "k1")
    assert (res.returncode, res.stdout.splitlines()) == (0, expect), res
    res = ros2(stack.env, "param", "describe", "/backstepping", "k1", "k2")
    assert [line for line in res.stdout.splitlines() if line.startswith("Parameter name")] \
        == ["Parameter name: k1", "Parameter name: k2"], res
    res = ros2(stack.env, "param", "describe", "/no_such_node", "k1", "--timeout", "1")
    assert (res.returncode, res.stderr) == (1, "Node not found\n"), res


def test_param_load_of_a_dumped_file(stack, tmp_path):
    env = stack.env
    res = ros2(env, "param", "dump", "/backstepping")
    assert res.returncode == 0, res.stderr
    dumped = yaml.safe_load(res.stdout)
    params = dumped["/backstepping"]["ros__parameters"]
    params["k1"] = 17.5
    file = tmp_path / "backstepping.yaml"
    file.write_text(yaml.dump(dumped))
    res = ros2(env, "param", "load", "/backstepping", str(file))
    assert res.returncode == 0, res.stderr
    assert "Set parameter k1 successful" in res.stdout.splitlines()
    # One line per parameter; the read-only one of every rclpy node is refused.
    assert len(res.stdout.splitlines()) + len(res.stderr.splitlines()) == len(params)
    assert "Set parameter start_type_description_service failed: Trying to set a read-only " \
           "parameter: start_type_description_service.\n" in res.stderr, res
    res = ros2(env, "param", "get", "/backstepping", "k1")
    assert res.stdout == "Double value is: 17.5\n", res

    # The '/**' entry loads into any node, unless --no-use-wildcard; a refusal is reported.
    wildcard = tmp_path / "wildcard.yaml"
    wildcard.write_text("/**:\n  ros__parameters:\n    k2: 4.5\n    k3: -1.0\n")
    res = ros2(env, "param", "load", "/backstepping", str(wildcard))
    assert (res.returncode, res.stdout) == (0, "Set parameter k2 successful\n"), res
    assert res.stderr.startswith("Set parameter k3 failed: "), res
    assert ros2(env, "param", "get", "/backstepping", "k2").stdout == "Double value is: 4.5\n"
    res = ros2(env, "param", "load", "/backstepping", str(wildcard), "--no-use-wildcard")
    assert (res.returncode, res.stderr) == (
        1, "Param file does not contain selected parameters\n"), res


def test_service_type_and_call(stack):
    env = stack.env
    res = ros2(env, "service", "type", "/plant/reset")
    assert (res.returncode, res.stdout) == (0, "std_srvs/srv/Trigger\n"), res
    res = ros2(env, "service", "type", "/no_such_service", "--spin-time", "1")
    assert (res.returncode, res.stdout, res.stderr) == (1, "", ""), res

    res = ros2(env, "service", "call", "/mpc/reset", "std_srvs/srv/Trigger")
    assert res.returncode == 0, res.stderr
    m = re.fullmatch(r"(waiting for service to become available...\n)?"
                     r"requester: making request: std_srvs.srv.Trigger_Request\(\)\n\n"
                     r"response:\nstd_srvs.srv.Trigger_Response\(success=True, "
                     r"message='[^']*'\)\n\n", res.stdout)
    assert m, res.stdout

    res = ros2(env, "service", "call", "/backstepping/get_parameters",
               "rcl_interfaces/srv/GetParameters", "{names: [k1]}")
    assert res.returncode == 0, res.stderr
    assert "requester: making request: rcl_interfaces.srv.GetParameters_Request(" \
           "names=['k1'])\n\nresponse:\nrcl_interfaces.srv.GetParameters_Response(values=" \
           "[rcl_interfaces.msg.ParameterValue(type=3, " in res.stdout, res.stdout

    res = ros2(env, "service", "call", "/mpc/reset", "std_srvs/srv/Nope")
    assert (res.returncode, res.stderr) == (1, "The passed service type is invalid\n"), res
    res = ros2(env, "service", "call", "/mpc/reset", "std_srvs/srv/Trigger", "{nope: 1}")
    assert res.returncode == 1 and res.stderr.startswith("Failed to populate field: "), res

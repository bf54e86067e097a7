"""The added verbs' output and argument formats, without a graph, against the text ros2cli
(jazzy) prints: ros2node info, ros2topic list -v / info -v / bw, ros2param describe / load,
ros2service call, ros2pkg list / executables, ros2interface show."""
from __future__ import annotations

import os
import stat
import sys

import pytest
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, Parameter,
                                ParameterDescriptor, SetParametersResult)
from rcl_interfaces.msg import ParameterType as T
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.topic_endpoint_info import TopicEndpointInfo, TopicEndpointTypeEnum
from rclpy.type_hash import TypeHash
from std_srvs.srv import Trigger

from quad_ros2cli import build_parser
from quad_ros2cli.convert import set_message_fields
from quad_ros2cli.interface import InterfaceLine, show_lines
from quad_ros2cli.node import format_node_info
from quad_ros2cli.param import format_descriptor, load_lines, parameters_from_file
from quad_ros2cli.pkg import executable_lines, package_names
from quad_ros2cli.service import format_request, format_response, get_service
from quad_ros2cli.topic import Bandwidth, format_bw, format_info, format_list

# `ros2 interface show nav_msgs/msg/Odometry` of ROS 2 Jazzy.
ODOMETRY = """\
# This represents an estimate of a position and velocity in free space.
# The pose in this message should be specified in the coordinate frame given by header.frame_id
# The twist in this message should be specified in the coordinate frame given by the child_frame_id

# Includes the frame id of the pose parent.
std_msgs/Header header
	builtin_interfaces/Time stamp
		int32 sec
		uint32 nanosec
	string frame_id

# Frame id the pose points to. The twist is in this coordinate frame.
string child_frame_id

# Estimated pose that is typically relative to a fixed world frame.
geometry_msgs/PoseWithCovariance pose
	Pose pose
		Point position
			float64 x
			float64 y
			float64 z
		Quaternion orientation
			float64 x 0
			float64 y 0
			float64 z 0
			float64 w 1
	float64[36] covariance

# Estimated linear and angular velocity relative to child_frame_id.
geometry_msgs/TwistWithCovariance twist
	Twist twist
		Vector3  linear
			float64 x
			float64 y
			float64 z
		Vector3  angular
			float64 x
			float64 y
			float64 z
	float64[36] covariance
"""


# -- node info --------------------------------------------------------------------------
def test_node_info_prints_each_section_and_an_empty_line_for_an_empty_one():
    sections = ([("/cmd", ("geometry_msgs/msg/Twist",)), ("/_hidden", ("std_msgs/msg/Empty",))],
                [("/state", ("nav_msgs/msg/Odometry",)), ("/x", ("a/msg/A", "b/msg/B"))],
                [("/plant/reset", ("std_srvs/srv/Trigger",))], [], [], [])
    assert format_node_info("/plant", sections) == (
        "/plant\n"
        "  Subscribers:\n"
        "    /cmd: geometry_msgs/msg/Twist\n"
        "  Publishers:\n"
        "    /state: nav_msgs/msg/Odometry\n"
        "    /x: a/msg/A, b/msg/B\n"
        "  Service Servers:\n"
        "    /plant/reset: std_srvs/srv/Trigger\n"
        "  Service Clients:\n"
        "\n"
        "  Action Servers:\n"
        "\n"
        "  Action Clients:\n"
        "\n")
    shown = format_node_info("/plant", sections, include_hidden=True)
    assert "    /_hidden: std_msgs/msg/Empty\n" in shown


# -- topic list -v / info -v / bw ---------------------------------------------------------
def test_topic_list_verbose_blocks_and_plurals():
    info = [("/a", ["std_msgs/msg/String"], 1, 0), ("/b", ["x/msg/X", "y/msg/Y"], 2, 3),
            ("/c", ["std_msgs/msg/Empty"], 0, 1)]
    assert format_list(info, verbose=True) == (
        "\nPublished topics:\n"
        " * /a [std_msgs/msg/String] 1 publisher\n"
        " * /b [x/msg/X, y/msg/Y] 2 publishers\n"
        "\nSubscribed topics:\n"
        " * /b [x/msg/X, y/msg/Y] 3 subscribers\n"
        " * /c [std_msgs/msg/Empty] 1 subscriber\n")
    assert format_list(info, show_types=True) == (
        "/a [std_msgs/msg/String]\n/b [x/msg/X, y/msg/Y]\n/c [std_msgs/msg/Empty]\n")
    assert format_list(info) == "/a\n/b\n/c\n"


def endpoint(node, kind, gid_start):
    return TopicEndpointInfo(
        node_name=node, node_namespace="/", topic_type="nav_msgs/msg/Odometry",
        topic_type_hash=TypeHash(version=1, value=bytes(range(32))), endpoint_type=kind,
        endpoint_gid=list(range(gid_start, gid_start + 16)),
        qos_profile=QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))


def test_topic_info_counts_and_verbose_endpoint_blocks():
    pub = endpoint("plant", TopicEndpointTypeEnum.PUBLISHER, 0)
    sub = endpoint("backstepping", TopicEndpointTypeEnum.SUBSCRIPTION, 16)
    types = ["nav_msgs/msg/Odometry"]
    assert format_info(types, [pub], [sub, sub]) == (
        "Type: nav_msgs/msg/Odometry\nPublisher count: 1\nSubscription count: 2\n")
    block = ("Node name: {}\nNode namespace: /\nTopic type: nav_msgs/msg/Odometry\n"
             "Topic type hash: RIHS01_000102030405060708090a0b0c0d0e0f101112131415161718191a"
             "1b1c1d1e1f\nEndpoint type: {}\nGID: {}\nQoS profile:\n  Reliability: RELIABLE\n"
             "  History (Depth): KEEP_LAST (1)\n  Durability: VOLATILE\n"
             "  Lifespan: 0 nanoseconds\n  Deadline: 0 nanoseconds\n"
             "  Liveliness: SYSTEM_DEFAULT\n  Liveliness lease duration: 0 nanoseconds\n\n")
    assert format_info(types, [pub], [sub], verbose=True) == (
        "Type: nav_msgs/msg/Odometry\n\nPublisher count: 1\n\n"
        + block.format("plant", "PUBLISHER", ".".join(f"{i:02x}" for i in range(16)))
        + "Subscription count: 1\n\n"
        + block.format("backstepping", "SUBSCRIPTION",
                       ".".join(f"{i:02x}" for i in range(16, 32))))
    # A topic of several types prints them as a list, as ros2topic does.
    assert format_info(["a/msg/A", "b/msg/B"], [], []).startswith("Type: ['a/msg/A', 'b/msg/B']\n")


def test_bw_report_in_bytes_kilobytes_and_megabytes():
    bw = Bandwidth(window_size=3)
    assert bw.get_bw(10.0) is None
    for i, size in enumerate((100, 200, 300, 400)):
        bw.on_message(size, 1.0 + 0.1 * i)
    # The window holds the last 3 messages (200, 300, 400 B from t = 1.1 s): 900 B in 0.9 s.
    assert bw.get_bw(2.0) == pytest.approx((1000.0, 3, 300.0, 200, 400))
    assert format_bw(999.0, 3, 300.0, 200, 400) == (
        "999 B/s from 3 messages\n\tMessage size mean: 300 B min: 200 B max: 400 B")
    assert format_bw(35012.0, 100, 700.0, 700, 700) == (
        "35.01 KB/s from 100 messages\n\tMessage size mean: 0.70 KB min: 0.70 KB max: 0.70 KB")
    assert format_bw(2.5e6, 10, 2.5e5, 1e5, 4e5) == (
        "2.50 MB/s from 10 messages\n\tMessage size mean: 0.25 MB min: 0.10 MB max: 0.40 MB")


# -- param describe / load ----------------------------------------------------------------
def test_param_describe_prints_type_description_and_constraints():
    d = ParameterDescriptor(name="k1", type=T.PARAMETER_DOUBLE, description="z gain",
                            floating_point_range=[FloatingPointRange(from_value=0.001,
                                                                     to_value=1000.0)])
    assert format_descriptor(d) == ("Parameter name: k1\n  Type: double\n"
                                    "  Description: z gain\n  Constraints:\n"
                                    "    Min value: 0.001\n    Max value: 1000.0\n")
    d = ParameterDescriptor(name="n", type=T.PARAMETER_INTEGER, read_only=True,
                            integer_range=[IntegerRange(from_value=1, to_value=9, step=2)],
                            additional_constraints="odd")
    assert format_descriptor(d) == ("Parameter name: n\n  Type: integer\n  Constraints:\n"
                                    "    Read only: true\n    Min value: 1\n"
                                    "    Max value: 9\n    Step: 2\n"
                                    "    Additional constraints: odd\n")
    bare = ParameterDescriptor(name="s", type=T.PARAMETER_STRING_ARRAY)
    assert format_descriptor(bare) == ("Parameter name: s\n  Type: string array\n"
                                       "  Constraints:\n")


DUMPED = """\
/**:
  ros__parameters:
    k2: 4.0
    use_sim_time: false
/backstepping:
  ros__parameters:
    k1: 20.0
    limits:
      tilt: 0.6
    mode: helix
    gains: [1.0, 2.0]
"""


def test_param_load_reads_a_dumped_file_with_the_wildcard_entry_first(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(DUMPED)
    params = parameters_from_file(str(f), use_wildcard=True)
    got = {p.name: p.value for p in params}
    assert list(got)[:2] == ["k2", "use_sim_time"]
    assert got["k1"].type == T.PARAMETER_DOUBLE and got["k1"].double_value == 20.0
    assert got["limits.tilt"].double_value == 0.6
    assert got["mode"].type == T.PARAMETER_STRING and got["mode"].string_value == "helix"
    assert list(got["gains"].double_array_value) == [1.0, 2.0]
    assert got["use_sim_time"].type == T.PARAMETER_BOOL
    names = [p.name for p in parameters_from_file(str(f), use_wildcard=False)]
    assert "k2" not in names and "k1" in names

    only_wildcard = tmp_path / "w.yaml"
    only_wildcard.write_text("/**:\n  ros__parameters:\n    k2: 4.0\n")
    assert [p.name for p in parameters_from_file(str(only_wildcard), True)] == ["k2"]
    with pytest.raises(RuntimeError, match="does not contain selected parameters"):
        parameters_from_file(str(only_wildcard), use_wildcard=False)


@pytest.mark.parametrize("text", ["- a\n- b\n", "", "/n:\n  k1: 1.0\n",
                                  "/n:\n  ros__parameters:\n", "a: [\n"])
def test_param_load_refuses_what_is_not_a_parameter_file(tmp_path, text):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(RuntimeError):
        parameters_from_file(str(f), use_wildcard=True)
    with pytest.raises(RuntimeError, match="Cannot read"):
        parameters_from_file(str(tmp_path / "missing.yaml"), use_wildcard=True)


def test_param_load_reports_each_parameter_as_ros2param_does():
    params = [Parameter(name=n) for n in ("k1", "k2", "k3")]
    results = [SetParametersResult(successful=True),
               SetParametersResult(successful=False, reason="k2 out of range"),
               SetParametersResult(successful=True, reason="rebuilt")]
    lines = load_lines(params, results)
    assert lines == [(sys.stdout, "Set parameter k1 successful"),
                     (sys.stderr, "Set parameter k2 failed: k2 out of range"),
                     (sys.stdout, "Set parameter k3 successful: rebuilt")]
    with pytest.raises(RuntimeError, match="Not all parameters set"):
        load_lines(params, results[:2])


# -- service call ---------------------------------------------------------------------------
def test_service_call_fills_the_request_and_prints_request_and_response():
    req = GetParameters.Request()
    set_message_fields(req, {"names": ["k1", "k2"]})
    assert format_request(req) == (
        "requester: making request: rcl_interfaces.srv.GetParameters_Request("
        "names=['k1', 'k2'])\n")
    req = SetParameters.Request()
    set_message_fields(req, {"parameters": [{"name": "k1", "value": {"type": 3,
                                                                     "double_value": 2}}]})
    assert req.parameters[0].name == "k1" and req.parameters[0].value.double_value == 2.0
    assert format_request(Trigger.Request()) == (
        "requester: making request: std_srvs.srv.Trigger_Request()\n")
    assert format_response(Trigger.Response(success=True, message="reset")) == (
        "response:\nstd_srvs.srv.Trigger_Response(success=True, message='reset')\n")
    with pytest.raises(AttributeError):
        set_message_fields(Trigger.Request(), {"nope": 1})
    with pytest.raises(TypeError, match="expected to be a dictionary"):
        set_message_fields(Trigger.Request(), "5")


def test_service_types_are_resolved_as_ros2service_does():
    assert get_service("std_srvs/srv/Trigger") is Trigger
    assert get_service("std_srvs/Trigger") is Trigger
    for bad in ("std_srvs/srv/Nope", "nope/srv/X", "std_srvs", "a/b/c/d"):
        with pytest.raises(RuntimeError, match="The passed service type is invalid"):
            get_service(bad)
    with pytest.raises(RuntimeError, match="The passed type is not a service"):
        get_service("std_srvs/srv/Trigger_Request")


# -- pkg list / executables ---------------------------------------------------------------
def make_prefix(root, packages: dict):
    index = root / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / ".hidden").write_text("")
    for pkg, files in packages.items():
        (index / pkg).write_text("")
        for rel, executable in files.items():
            path = root / "lib" / pkg / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("#!/bin/sh\n")
            if executable:
                path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return root


def test_pkg_list_and_executables_read_the_ament_index(tmp_path, monkeypatch):
    a = make_prefix(tmp_path / "a", {"zeta_pkg": {"run": True},
                                     "alpha_pkg": {"b_tool": True, "a_tool": True,
                                                   "data.txt": False, ".git/hook": True,
                                                   "sub/c_tool": True}})
    b = make_prefix(tmp_path / "b", {"alpha_pkg": {"other": True}})
    monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join([str(a), str(b)]))
    names = package_names()
    assert names == sorted(names) and {"alpha_pkg", "zeta_pkg"} <= set(names)
    assert ".hidden" not in names
    # The first prefix holding a package is its prefix; sorted paths, as ros2pkg prints.
    assert executable_lines(["alpha_pkg"]) == ["alpha_pkg a_tool", "alpha_pkg b_tool",
                                               "alpha_pkg c_tool"]
    assert executable_lines(["zeta_pkg", "alpha_pkg"])[-1] == "zeta_pkg run"
    assert executable_lines(["zeta_pkg"], full_path=True) == [str(a / "lib/zeta_pkg/run")]
    with pytest.raises(RuntimeError, match="Package 'no_pkg' not found"):
        executable_lines(["no_pkg"])


# -- interface show -----------------------------------------------------------------------
def test_interface_show_odometry_expands_nested_types_without_their_comments():
    assert "".join(line + "\n" for line in show_lines("nav_msgs/msg/Odometry")) == ODOMETRY


def test_interface_show_comment_options():
    no_comments = list(show_lines("nav_msgs/msg/Odometry", show_comments=False))
    assert no_comments == [line for line in ODOMETRY.splitlines()
                           if line and not line.startswith("#")]
    # Jazzy's rosidl_adapter dedents a trailing comment, so ros2interface's cut (one
    # character before where the comment text starts) keeps the '#'.
    trigger = list(show_lines("std_srvs/srv/Trigger", show_comments=False))
    assert trigger == ["---", "bool success   #", "string message #"]
    everything = list(show_lines("std_msgs/msg/Header", True, True))
    assert "\t# This message communicates ROS Time defined here:" in everything
    assert everything[0] == "# Standard metadata for higher-level stamped data types."


@pytest.mark.parametrize("text, comment, trailing, nested", [
    ("# a comment", True, None, None),
    ("#", False, None, None),                      # nothing left of it: not a comment
    ("float64 x  # meters", False, "meters", None),
    ("float64 x # [m] position", False, "position", None),
    ("  # indented", False, None, None),
    ("uint8 MODE=1 # constant", False, None, None),
    ("Pose[] poses", False, None, "geometry_msgs/msg/Pose"),
    ("std_msgs/Header header", False, None, "std_msgs/msg/Header"),
    ("string<=8[<=3] names", False, None, None),
    ("---", False, None, None),
])
def test_interface_lines_are_classified_as_rosidl_adapter_parses_them(text, comment,
                                                                       trailing, nested):
    line = InterfaceLine("geometry_msgs", text)
    assert (line.is_comment, line.trailing_comment, line.nested_type) == \
        (comment, trailing, nested)


# -- usage ----------------------------------------------------------------------------------
@pytest.mark.parametrize("argv", [
    ["node", "info"], ["topic", "info"], ["topic", "bw", "/state", "--window", "0"],
    ["topic", "bw"], ["param", "describe", "/backstepping"], ["param", "load", "/n"],
    ["service", "type"], ["service", "call", "/x"], ["pkg", "frobnicate"],
    ["interface", "show"], ["interface", "show", "a/msg/B", "--no-comments",
                            "--all-comments"],
])
def test_new_verbs_usage_errors_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(argv)
    assert e.value.code == 2
    assert "usage:" in capsys.readouterr().err


def test_new_verbs_parse_ros2cli_command_lines():
    p = build_parser()
    a = p.parse_args(["topic", "bw", "/state"])
    assert a.topic == "/state" and a.window == 100
    a = p.parse_args(["topic", "info", "/state", "-v"])
    assert a.verbose
    a = p.parse_args(["param", "load", "/n", "f.yaml", "--no-use-wildcard"])
    assert (a.node_name, a.parameter_file, a.no_use_wildcard) == ("/n", "f.yaml", True)
    a = p.parse_args(["service", "call", "/s", "std_srvs/srv/Empty"])
    assert a.values == "{}" and a.rate is None
    a = p.parse_args(["pkg", "executables", "--full-path"])
    assert a.package_name is None and a.full_path
    a = p.parse_args(["node", "info", "/plant", "--include-hidden"])
    assert a.node_name == "/plant" and a.include_hidden

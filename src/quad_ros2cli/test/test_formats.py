"""The subset's output and argument formats, as ros2cli (jazzy) prints and parses them:
message YAML of rosidl_runtime_py.message_to_yaml, ros2param's value typing, the dump's
nesting, usage errors."""
from __future__ import annotations

import pytest
from geometry_msgs.msg import Vector3
from rcl_interfaces.msg import ParameterType as T
from sensor_msgs.msg import JointState

from quad_ros2cli import build_parser
from quad_ros2cli.convert import message_to_yaml
from quad_ros2cli.param import insert_nested, parse_value, value_of

JOINTS = JointState(name=["m1", "m2"], velocity=[1.0, 2.5])


def test_message_yaml_is_rosidl_runtime_pys():
    assert message_to_yaml(Vector3(x=1.0, y=2.0, z=3.0)) == "x: 1.0\ny: 2.0\nz: 3.0\n"
    assert message_to_yaml(JOINTS) == (
        "header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: ''\n"
        "name:\n- m1\n- m2\nposition: []\nvelocity:\n- 1.0\n- 2.5\neffort: []\n")


def test_no_arr_and_truncate_length_print_as_ros2_topic_echo_does():
    text = message_to_yaml(JOINTS, no_arr=True)
    assert "name: '<sequence type: string, length: 2>'\n" in text
    assert "velocity: '<sequence type: double, length: 2>'\n" in text
    assert "name:\n- abc...\n" in message_to_yaml(JointState(name=["abcdefgh"]),
                                                  truncate_length=3)


@pytest.mark.parametrize("text, kind, value", [
    ("20", T.PARAMETER_INTEGER, 20), ("20.0", T.PARAMETER_DOUBLE, 20.0),
    ("true", T.PARAMETER_BOOL, True), ("helix", T.PARAMETER_STRING, "helix"),
    ("[1, 2]", T.PARAMETER_INTEGER_ARRAY, [1, 2]),
    ("[1.5, 2.0]", T.PARAMETER_DOUBLE_ARRAY, [1.5, 2.0]),
    ("{a: 1}", T.PARAMETER_STRING, "{a: 1}"),
])
def test_param_set_values_are_typed_as_ros2param_types_them(text, kind, value):
    pv = parse_value(text)
    assert pv.type == kind and value_of(pv) == value


def test_dump_nests_dotted_names():
    tree: dict = {}
    for name, v in (("k1", 1.0), ("limits.tilt", 0.6), ("limits.rate.max", 3.0)):
        insert_nested(tree, name, v)
    assert tree == {"k1": 1.0, "limits": {"tilt": 0.6, "rate": {"max": 3.0}}}


@pytest.mark.parametrize("argv", [["topic", "echo"], ["frobnicate"],
                                  ["param", "set", "/plant"]])
def test_usage_errors_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(argv)
    assert e.value.code == 2
    assert "usage:" in capsys.readouterr().err

"""share/quad_bringup/launch/fly.launch.py starts the nodes of ./quad fly with the same
parameters. Read here through stand-ins for launch and launch_ros where those are not
installed (the ROS 2 wheels have neither); test/integration/test_launch.py runs it for
real where they are."""
from __future__ import annotations

import importlib.util
import sys
import types

import pytest
import yaml

from quad_bringup.graph import graph_nodes, package_prefix
from quad_bringup.launcher import node_specs

LAUNCH_FILE = package_prefix("quad_bringup") / "share" / "quad_bringup" / "launch" / \
    "fly.launch.py"


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stand_ins():
    launch = types.ModuleType("launch")
    launch.LaunchDescription = lambda entities: list(entities)
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = type("DeclareLaunchArgument", (_Recorded,), {})
    actions.OpaqueFunction = type("OpaqueFunction", (_Recorded,), {})
    subs = types.ModuleType("launch.substitutions")

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]
    subs.LaunchConfiguration = LaunchConfiguration
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = type("Node", (_Recorded,), {})
    return {"launch": launch, "launch.actions": actions, "launch.substitutions": subs,
            "launch_ros": launch_ros, "launch_ros.actions": ros_actions}


def launched(arguments: dict):
    """(declared arguments, Node kwargs) of the launch file for ``arguments``."""
    saved = {k: sys.modules.get(k) for k in _stand_ins()}
    sys.modules.update(_stand_ins())
    try:
        spec = importlib.util.spec_from_file_location("fly_launch", LAUNCH_FILE)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        entities = mod.generate_launch_description()
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities
                if type(e).__name__ == "DeclareLaunchArgument"}
    (opaque,) = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    context = {**declared, **arguments}
    return declared, [n.kwargs for n in opaque.kwargs["function"](context)]


def as_ros_args(node: dict) -> list:
    """A launch_ros Node's parameters and remappings as the ros2 run arguments they mean."""
    args = []
    for p in node["parameters"]:
        if isinstance(p, str):
            args += ["--params-file", p]
    for p in node["parameters"]:
        if isinstance(p, dict):
            for k, v in p.items():
                args += ["-p", f"{k}:={yaml.safe_dump(v).strip().removesuffix('...').strip()}"]
    if node["namespace"]:
        args += ["-r", f"__ns:={node['namespace']}"]
    for a, b in node["remappings"]:
        args += ["-r", f"{a}:={b}"]
    return args


def typed(args: list) -> list:
    """ros args with every -p value read as YAML (so 30.0 and '30.0' compare equal)."""
    out = []
    for a in args:
        if ":=" in a and not a.startswith(("__ns", "/")):
            k, v = a.split(":=", 1)
            out.append((k, yaml.safe_load(v)))
        else:
            out.append(a)
    return out


def test_the_launch_file_is_installed_and_declares_its_arguments():
    assert LAUNCH_FILE.is_file()
    declared, _ = launched({})
    assert declared == {"config": "tuned", "mode": "", "namespace": "", "gains": "",
                        "duration": "", "position": "backstepping", "attitude": "mpc",
                        "estimator": "", "compose": "false"}


@pytest.mark.parametrize("arguments, overrides, namespace, gains", [
    ({}, {}, "", None),
    ({"config": "paper", "mode": "realtime", "duration": "30.0"},
     {"plant": {"mode": "realtime", "duration": "30.0"}}, "", None),
    ({"namespace": "/quad1", "gains": "GAINS"}, {}, "/quad1", "GAINS"),
    ({"position": "se3", "attitude": "mpc", "config": "paper"}, {}, "", None),
    ({"position": "backstepping", "attitude": "se3", "gains": "GAINS"}, {}, "", "GAINS"),
    # The estimator gets the plant's period and pose schedule, as ./quad fly gives them.
    ({"estimator": "ekf"}, {"plant": {"sensors": "true"}, "estimator": {
        "control_period": "0.01", "pose_period": "0.02", "pose_latency": "0.02"}}, "", None),
])
def test_the_launch_file_starts_the_nodes_of_quad_fly(arguments, overrides, namespace, gains,
                                                      tmp_path):
    if gains:
        g = tmp_path / "gains.yaml"
        # A /** file goes to the position loop; a node's own entry to that node alone.
        g.write_text("/**:\n  ros__parameters:\n    k1: 20.0\n" if "attitude" not in arguments
                     else "/**/backstepping:\n  ros__parameters:\n    k1: 20.0\n"
                     "/**/se3_attitude:\n  ros__parameters:\n    kr_roll: 1.0\n")
        arguments = {**arguments, "gains": str(g)}
        gains = str(g)
    _, nodes = launched(arguments)
    graph = graph_nodes(arguments.get("position", "backstepping"),
                        arguments.get("attitude", "mpc"), arguments.get("estimator", ""))
    specs = node_specs(arguments.get("config", "tuned"), gains, overrides, namespace, graph)
    assert [(n["package"], n["executable"]) for n in nodes] == [g[:2] for g in graph]
    for node, (pkg, exe, args) in zip(nodes, specs):
        assert node["namespace"] == (namespace or None)
        assert typed(as_ros_args(node)) == typed(args), pkg
        # On the plant's clock; the plant, which is that clock, does not take it back.
        assert node["parameters"][-1]["use_sim_time"] is (pkg != "quad_sim")


def test_a_bad_config_name_fails_before_any_node_starts():
    with pytest.raises(LookupError, match="no config 'nope'"):
        launched({"config": "nope"})


def test_a_launch_argument_gets_the_type_its_node_declares():
    # duration:=30 is the double 30.0 the plant declares (as YAML it is the integer 30,
    # which rclpy refuses for a double parameter); a value the node refuses fails first.
    _, nodes = launched({"duration": "30"})
    values = nodes[0]["parameters"][-1]
    assert values["duration"] == 30.0 and type(values["duration"]) is float
    assert values["use_sim_time"] is False
    with pytest.raises(ValueError, match="duration"):
        launched({"duration": "-5"})


@pytest.mark.parametrize("arguments", [{}, {"namespace": "/quad1", "duration": "30"}])
def test_compose_true_starts_one_container_holding_the_same_nodes(arguments):
    _, separate = launched(arguments)
    _, (container,) = launched({**arguments, "compose": "true"})
    assert (container["package"], container["executable"]) == ("quad_bringup", "container")
    from quad_bringup.container import parse
    _, members = parse(container["arguments"])
    assert [(m.package, m.executable) for m in members] == \
        [(n["package"], n["executable"]) for n in separate]
    for m, node in zip(members, separate):
        assert typed(m.ros_args) == typed(as_ros_args(node)), m.package


def test_compose_is_true_or_false():
    with pytest.raises(ValueError, match="compose"):
        launched({"compose": "yes"})

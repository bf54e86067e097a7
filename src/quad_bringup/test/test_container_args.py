"""The container's command line: each --node with its own --ros-args, one-line refusals."""
from __future__ import annotations

import pytest

from quad_bringup.container import node_factory, parse


def test_each_node_gets_its_own_ros_args():
    status, members = parse(["--status", "s.json", "--node", "quad_sim", "plant", "--ros-args",
                             "-p", "duration:=5.0", "-r", "__ns:=/q1", "--",
                             "--node", "quad_mpc", "controller",
                             "--node", "quad_trajectory", "reference", "--ros-args",
                             "--params-file", "f.yaml"])
    assert status == "s.json"
    assert [(m.package, m.executable) for m in members] == [
        ("quad_sim", "plant"), ("quad_mpc", "controller"), ("quad_trajectory", "reference")]
    assert members[0].ros_args == ["-p", "duration:=5.0", "-r", "__ns:=/q1"]
    assert members[1].ros_args == []
    assert members[2].ros_args == ["--params-file", "f.yaml"]


@pytest.mark.parametrize("argv, why", [
    ([], "no --node given"),
    (["--node", "quad_sim"], "--node wants PACKAGE EXECUTABLE"),
    (["quad_sim", "plant"], "unexpected 'quad_sim'"),
    (["--node", "quad_sim", "--ros-args"], "--node wants PACKAGE EXECUTABLE"),
])
def test_a_bad_command_line_is_one_reason(argv, why):
    with pytest.raises(ValueError, match=why):
        parse(argv)


def test_every_node_of_the_graph_can_be_held_and_nothing_else():
    import quad_sim.plant  # noqa: F401 (shadows the package's entry of the same name)
    from quad_bringup.graph import graph_nodes
    from quad_core.contract import LOOPS
    for lp in LOOPS:
        assert callable(node_factory(lp.package, lp.executable))
    for pkg, exe, _ in graph_nodes():
        assert callable(node_factory(pkg, exe))
    with pytest.raises(LookupError, match="not a node a container can hold"):
        node_factory("quad_bringup", "fly")
    with pytest.raises(LookupError, match="no executable 'nope'"):
        node_factory("quad_sim", "nope")

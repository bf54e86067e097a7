"""The loops of the built workspace, as their packages register them (entry points of group
quad_core.loops, written by colcon into install/), and a new loop package that registers
itself the same way, with no edit to quad_core (docs/design.md, Loops)."""
from __future__ import annotations

import ast
import importlib.metadata
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from quad_core.contract import ATTITUDE_LOOP, LOOP_GROUP, LOOPS, POSITION_LOOP
from quad_core.params import declared
from quad_core.types import Reference, VehicleState

SRC = Path(__file__).resolve().parents[2] / "src"


def registrations(setup_py: Path) -> list:
    """The ``quad_core.loops`` entry points a package's setup.py declares."""
    for node in ast.walk(ast.parse(setup_py.read_text())):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == LOOP_GROUP:
                    return [e.value for e in v.elts]
    return []


def test_every_loop_a_setup_py_declares_is_registered_and_only_those():
    declared_eps = {f.parent.name: registrations(f) for f in SRC.glob("*/setup.py")}
    want = {(pkg, ep.split("=")[0].strip()) for pkg, eps in declared_eps.items() for ep in eps}
    assert {(lp.package, lp.node) for lp in LOOPS} == want
    assert {lp.role for lp in LOOPS} == {POSITION_LOOP, ATTITUDE_LOOP}


def test_each_loop_runs_an_executable_of_its_package():
    for lp in LOOPS:
        dist = importlib.metadata.distribution(lp.package)
        scripts = {e.name for e in dist.entry_points if e.group == "console_scripts"}
        assert lp.executable in scripts, (lp.node, scripts)


def test_each_loop_builds_its_role_s_law_from_its_declared_defaults():
    state = VehicleState(0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                         (0.0, 0.0, 0.0))
    for lp in LOOPS:
        law = lp.law({p.name: p.default for p in declared(lp.params)})
        if lp.role == POSITION_LOOP:
            cmd = law.update(state, Reference(0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0),
                                              (0.0, 0.0, 0.0), 0.0, 0.0))
            assert cmd.thrust > 0.0, lp.node
        else:
            assert len(law.torque(0.0, state, (0.0, 0.0, 0.0), 0.0)) == 3, lp.node
        tuned = {p.name for p in declared(lp.params)}
        assert {g.param for g in lp.tuning} <= tuned, lp.node


NEW_PACKAGE = '''
from dataclasses import dataclass

from quad_core.contract import POSITION_LOOP, Loop
from quad_core.params import Gain, param
from quad_se3.geometric import SE3PositionController


@dataclass(frozen=True)
class HoverParams:
    mass: float = param(1.8, "kg, vehicle mass the controller assumes", 0.01, 1000.0)


def build(p: HoverParams):
    return SE3PositionController(p.mass, 9.81)


LOOP = Loop(POSITION_LOOP, "hover", "quad_hover", "position", "hover_position",
            HoverParams, build, (Gain("mass", 1.0, 2.0),))
'''

PROBE = '''
import json
from quad_bringup.graph import graph_nodes
from quad_bringup.preflight import merged_values
from quad_core.contract import POSITION_LOOP, loop_names
print(json.dumps({"names": loop_names(POSITION_LOOP),
                  "graph": graph_nodes("hover", "mpc")[2],
                  "values": merged_values("hover_position", None, overrides={"mass": "2.0"})}))
'''


def test_a_new_loop_package_registers_itself_with_its_entry_point(tmp_path):
    """A package installed with one entry point (here a dist-info folder, as pip writes it;
    colcon writes the same entry_points.txt into an egg-info) is a position loop of the
    graph: ./quad fly --position takes it, preflight checks its parameters."""
    pkg = tmp_path / "quad_hover"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "loops.py").write_text(textwrap.dedent(NEW_PACKAGE))
    info = tmp_path / "quad_hover-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: quad_hover\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text(f"[{LOOP_GROUP}]\n"
                                           "hover_position = quad_hover.loops:LOOP\n")
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ['PYTHONPATH']}"}
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout)
    assert "hover" in got["names"] and "backstepping" in got["names"]
    assert got["graph"] == ["quad_hover", "position", "hover_position"]
    assert got["values"] == {"mass": 2.0}

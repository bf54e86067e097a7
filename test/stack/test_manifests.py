"""Each package.xml declares exactly what the package's code imports, with rosdep keys.

The imports are read from the source (ast), mapped to rosdep keys (ROS packages are their
own keys; Python libraries are rosdep's python3-* keys, or the keys of the repository's
rosdep source src/quad_bringup/rosdep/quad.yaml where rosdep has none), and compared with
the manifest's exec_depend (package code) and test_depend (the package's tests).
"""
from __future__ import annotations

import ast
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from quad_core.contract import LOOPS

SRC = Path(__file__).resolve().parents[2] / "src"
PACKAGES = sorted(p.parent.name for p in SRC.glob("*/package.xml"))
ROS = {"rclpy", "std_msgs", "geometry_msgs", "nav_msgs", "sensor_msgs", "trajectory_msgs",
       "visualization_msgs", "diagnostic_msgs", "rosgraph_msgs", "builtin_interfaces",
       "rcl_interfaces", "std_srvs", "rosidl_parser", "ament_index_python", "launch",
       "launch_ros"}
PYTHON = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
          "matplotlib": "python3-matplotlib", "pytest": "python3-pytest",
          "osqp": "python3-osqp-pip", "mcap": "python3-mcap-pip",
          "mcap_ros2": "python3-mcap-ros2-support-pip", "dask": "python3-dask-pip",
          "distributed": "python3-distributed-pip"}
ROSDEP_SOURCE = SRC / "quad_bringup" / "rosdep" / "quad.yaml"


def imported_modules(files) -> set:
    """Top-level names of every absolute import (also inside functions)."""
    out = set()
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.Import):
                out.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module.split(".")[0])
    return out


def keys(modules: set, own: str) -> set:
    got = set()
    for m in modules - set(sys.stdlib_module_names) - {own, "__future__"}:
        if m in ROS or m in PACKAGES:
            got.add(m)
        elif m in PYTHON:
            got.add(PYTHON[m])
        else:
            raise AssertionError(f"{own} imports {m!r}: no rosdep key known for it")
    return got


def launched(pkg: str) -> set:
    """The packages whose nodes ``pkg`` starts (and whose node modules preflight loads):
    quad_bringup starts the plant, the reference and any loop of quad_core.contract.LOOPS."""
    if pkg != "quad_bringup":
        return set()
    return {"quad_sim", "quad_trajectory"} | {lp.package for lp in LOOPS}


def manifest(pkg: str) -> dict:
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    deps: dict = {}
    for tag in ("depend", "exec_depend", "test_depend", "build_depend"):
        deps[tag] = {e.text.strip() for e in root.findall(tag)}
    return deps


def code_files(pkg: str):
    """The package's modules and its launch files."""
    return [*(SRC / pkg / pkg).rglob("*.py"), *(SRC / pkg / "launch").glob("*.py")]


@pytest.mark.parametrize("pkg", PACKAGES)
def test_exec_depends_are_exactly_the_imports(pkg):
    m = manifest(pkg)
    declared = m["exec_depend"] | m["depend"]
    want = keys(imported_modules(code_files(pkg)), pkg) | launched(pkg)
    assert declared == want, (f"{pkg}/package.xml: missing {sorted(want - declared)}, "
                              f"not imported {sorted(declared - want)}")


@pytest.mark.parametrize("pkg", PACKAGES)
def test_test_depends_cover_the_package_tests(pkg):
    tests = list((SRC / pkg / "test").glob("*.py"))
    m = manifest(pkg)
    run = m["exec_depend"] | m["depend"]
    want = keys(imported_modules(tests), pkg) - run
    assert m["test_depend"] == want, (
        f"{pkg}/package.xml: test_depend missing {sorted(want - m['test_depend'])}, "
        f"not needed {sorted(m['test_depend'] - want)}")
    assert tests, f"{pkg} has no tests under src/{pkg}/test"


def test_every_key_outside_rosdep_is_in_the_repository_rosdep_source():
    source = yaml.safe_load(ROSDEP_SOURCE.read_text())
    used = set().union(*(manifest(p)["exec_depend"] | manifest(p)["test_depend"]
                         for p in PACKAGES))
    ours = {k for k in used if k.endswith("-pip")}
    assert ours <= set(source), f"{ROSDEP_SOURCE}: no entry for {sorted(ours - set(source))}"
    lock = (SRC.parent / "requirements.lock").read_text().lower()
    for key, entry in source.items():
        for distro in ("ubuntu", "debian"):
            pkgs = entry[distro]["pip"]["packages"]
            for name in pkgs:
                assert f"\n{name.lower()}==" in lock, f"{name} ({key}) is not pinned"


# The reference and every loop of the graph (quad_core.contract.LOOPS).
CONTROLLERS = ("quad_trajectory", *sorted({lp.package for lp in LOOPS}))


def closure(pkg: str) -> set:
    seen, todo = set(), [pkg]
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        if p in PACKAGES:
            m = manifest(p)
            todo += sorted(m["exec_depend"] | m["depend"])
    return seen


@pytest.mark.parametrize("pkg", CONTROLLERS)
def test_controllers_depend_on_the_contract_alone(pkg):
    deps = closure(pkg)
    ours = deps & set(PACKAGES)
    assert ours == {pkg, "quad_core"}, f"{pkg} pulls in {sorted(ours - {pkg})}"
    for heavy in ("python3-matplotlib", "python3-mcap-pip", "python3-mcap-ros2-support-pip"):
        assert heavy not in deps


def test_controller_nodes_load_no_plotting_or_recording_library():
    """What a controller node loads: the reference's node module, the loops' node class and
    every registered loop with the law it builds."""
    code = ("import sys\n"
            "import quad_trajectory.trajectory_node, quad_core.loop_nodes\n"
            "from quad_core.contract import LOOPS\n"
            "from quad_core.params import declared\n"
            "laws = [lp.law({p.name: p.default for p in declared(lp.params)}) for lp in LOOPS]\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('matplotlib', 'mcap', 'mcap_ros2', 'quad_sim', 'quad_bringup', 'quad_ros2cli'))\n"
            "print(' '.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"controllers load {out.stdout.strip()}"


def colcon_test(tmp_path, name: str, *args) -> tuple:
    """`colcon test` of the built workspace (its own log and result folders), one package at
    a time; (results folder, each package's output by name, `colcon test-result`)."""
    root = SRC.parent
    if not (root / "build").is_dir():
        pytest.fail("no build/: run the tests with ./quad test (it builds first)")
    results = tmp_path / f"results-{name}"
    run = subprocess.run(["colcon", "--log-base", str(tmp_path / f"log-{name}"), "test",
                          "--test-result-base", str(results),
                          "--return-code-on-test-failure", *args],
                         cwd=root, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    got = subprocess.run(["colcon", "test-result", "--test-result-base", str(results),
                          "--all"], cwd=root, capture_output=True, text=True, timeout=60)
    # The console shows "Starting >>> pkg", the package's output, "Finished <<< pkg".
    outputs = {}
    for block in run.stdout.split("Starting >>> ")[1:]:
        name, _, text = block.partition("\n")
        outputs[name.strip()] = text
    return results, outputs, got


def test_colcon_test_collects_every_package_tests(tmp_path):
    """`colcon test`, as a ROS install runs it, finds every package's own tests and imports
    them in the built workspace (collection only: ./quad test runs each of them once, from
    src/<pkg>/test; running them here again would double the suite)."""
    results, logs, _ = colcon_test(tmp_path, "collect", "--pytest-args", " --collect-only")
    assert sorted(p.parent.name for p in results.glob("*/pytest.xml")) == PACKAGES
    assert sorted(logs) == PACKAGES, sorted(logs)
    for pkg in PACKAGES:
        n = len([t for f in (SRC / pkg / "test").glob("test_*.py")
                 for t in re.findall(r"^def test_", f.read_text(), re.M)])
        m = re.search(r"(\d+) tests? collected", logs.get(pkg, ""))
        assert m and int(m.group(1)) >= n, f"{pkg}: {logs.get(pkg, 'no log')[-2000:]}"
        assert not re.search(r"\d+ errors?", logs[pkg]), logs[pkg][-2000:]


def test_colcon_test_runs_a_package_tests_and_reports_them(tmp_path):
    """The whole path once, on the package with the fewest tests: colcon runs them,
    writes pytest.xml and `colcon test-result` reads it."""
    smallest = min(PACKAGES, key=lambda p: sum(f.read_text().count("\ndef test_")
                                               for f in (SRC / p / "test").glob("*.py")))
    results, _, got = colcon_test(tmp_path, "run", "--packages-select", smallest)
    assert got.returncode == 0, got.stdout
    assert [p.parent.name for p in results.glob("*/pytest.xml")] == [smallest]
    last = got.stdout.splitlines()[-1]
    assert "0 errors, 0 failures" in last and not last.startswith("Summary: 0 tests"), last

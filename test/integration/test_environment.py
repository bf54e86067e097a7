"""An environment rclpy cannot start in is a start-up error: one line naming the variable,
exit 2, no traceback and no page of rcl or Fast DDS errors. The node executables (as
`ros2 run` starts them) and the `ros2` subset's graph verbs, as real processes."""
from __future__ import annotations

import subprocess

import pytest

from cli import ROS2, only_with_the_subset
from quad_bringup.graph import find_executable, graph_env, pick_domain_id, release_domain_id

# (what is wrong, how the environment gets it, a word the one line must contain)
BAD = [
    ("domain id above 232", {"ROS_DOMAIN_ID": "233"}, "ROS_DOMAIN_ID"),
    ("an RMW that is not installed", {"RMW_IMPLEMENTATION": "rmw_nope"}, "rmw_nope"),
    ("no HOME", {"HOME": None}, "HOME"),
]


def bad_env(change: dict) -> tuple:
    """A graph environment of its own domain with ``change`` applied (None: unset);
    (env, domain) and the domain to release."""
    domain = pick_domain_id()
    env = graph_env(domain)
    for k in ("ROS_HOME", "ROS_LOG_DIR"):
        env.pop(k, None)       # HOME alone would not be missed where these are set
    for k, v in change.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    return env, domain


def run_bad(cmd: list, change: dict) -> subprocess.CompletedProcess:
    env, domain = bad_env(change)
    try:
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60,
                              stdin=subprocess.DEVNULL)
    finally:
        release_domain_id(domain)


def assert_one_line(p: subprocess.CompletedProcess, prog: str, word: str) -> None:
    lines = p.stderr.splitlines()
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith(f"{prog}: ") and word in lines[0], p.stderr
    assert "Traceback" not in p.stderr and p.stdout == ""


@pytest.mark.parametrize("package, executable", [
    ("quad_sim", "plant"), ("quad_trajectory", "reference"),
    ("quad_backstepping", "controller"), ("quad_mpc", "controller"),
    ("quad_se3", "position"), ("quad_se3", "attitude"),
    ("quad_pid", "position"), ("quad_pid", "attitude")])
@pytest.mark.parametrize("what, change, word", BAD, ids=[b[0] for b in BAD])
def test_a_node_in_a_bad_environment_says_why_in_one_line(package, executable, what, change,
                                                          word):
    p = run_bad([str(find_executable(package, executable))], change)
    assert_one_line(p, executable, word)


@only_with_the_subset
@pytest.mark.parametrize("verb", [["node", "list"], ["topic", "list"]])
@pytest.mark.parametrize("what, change, word", BAD, ids=[b[0] for b in BAD])
def test_ros2_in_a_bad_environment_says_why_in_one_line(verb, what, change, word):
    p = run_bad([str(ROS2), *verb], change)
    assert_one_line(p, "ros2", word)


@only_with_the_subset
def test_ros2_verbs_that_read_files_only_do_not_need_a_graph_environment():
    # `pkg` and `interface` read the ament index: no participant, no environment check.
    p = run_bad([str(ROS2), "pkg", "list"], {"ROS_DOMAIN_ID": "233"})
    assert p.returncode == 0 and "quad_sim" in p.stdout.split(), p.stderr


@only_with_the_subset
@pytest.mark.parametrize("what, change, word", BAD, ids=[b[0] for b in BAD])
def test_ros2_run_of_a_node_in_a_bad_environment_is_the_node_one_line(what, change, word):
    p = run_bad([str(ROS2), "run", "quad_sim", "plant"], change)
    assert_one_line(p, "plant", word)

"""The README's set-up alone (`./quad setup`, then `source .venv/bin/activate` and
`source install/setup.bash`) gives a complete ament index: the project's packages and the
ROS 2 wheels' (nav_msgs, std_msgs, ...), so ament_index lookups and `ros2 interface show`
work as on a ROS install."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def shell(command: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("AMENT_PREFIX_PATH", "VIRTUAL_ENV", "PYTHONPATH", "COLCON_PREFIX_PATH")}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if not p.startswith(str(ROOT)))
    return subprocess.run(["bash", "-c", f"source .venv/bin/activate && "
                           f"source install/setup.bash && {command}"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


def test_the_wheels_packages_are_on_the_ament_index_after_the_readme_set_up():
    r = shell("python -c 'from ament_index_python.packages import get_package_prefix as p;"
              " print(p(\"nav_msgs\")); print(p(\"quad_sim\"))'")
    assert r.returncode == 0, r.stderr
    wheels, ours = r.stdout.split()
    assert Path(wheels) == ROOT / ".venv" and Path(ours) == ROOT / "install" / "quad_sim"
    r = shell("python -c 'from ament_index_python.packages import get_packages_with_prefixes"
              " as g; print(\" \".join(sorted(g())))'")
    names = r.stdout.split()
    assert {"nav_msgs", "std_msgs", "rclpy", "quad_core", "quad_bringup"} <= set(names)
    # Sourcing twice does not grow the path.
    r = shell("source .venv/bin/activate && echo $AMENT_PREFIX_PATH")
    assert r.stdout.strip().split(":").count(str(ROOT / ".venv")) == 1, r.stdout


def test_ros2_interface_show_and_pkg_work_after_the_readme_set_up():
    r = shell("ros2 interface show nav_msgs/msg/Odometry")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("# This represents an estimate of a position and velocity")
    assert "std_msgs/Header header" in r.stdout and "\tbuiltin_interfaces/Time stamp" in r.stdout
    r = shell("ros2 interface show nav_msgs/msg/Odometry | head -1")   # the reader leaves early
    assert r.returncode == 0 and r.stderr == "" and r.stdout.count("\n") == 1, r.stderr
    r = shell("ros2 pkg list")
    assert r.returncode == 0 and {"nav_msgs", "quad_sim"} <= set(r.stdout.split()), r.stderr
    r = shell("ros2 pkg executables quad_bringup")
    assert r.stdout.split("\n")[:4] == ["quad_bringup container", "quad_bringup fly",
                                        "quad_bringup plot", "quad_bringup recover"], r.stdout

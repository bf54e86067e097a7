"""`ros2 launch quad_bringup fly.launch.py` flies the helix, where launch is installed.

The ROS 2 wheels this project installs have neither launch nor launch_ros (nor ros2cli's
launch verb), so on a wheel-only machine this test is skipped and says so; the launch
file's nodes and parameters are checked against ./quad fly's in
src/quad_bringup/test/test_launch_file.py there."""
from __future__ import annotations

import importlib.util
import shutil
import signal
import subprocess

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from harness import Graph, wait_for
from quad_core.qos import QOS_LATCHED_READER


def test_ros2_launch_flies_the_helix(tmp_path):
    missing = [m for m in ("launch", "launch_ros", "ros2launch")
               if importlib.util.find_spec(m) is None]
    if missing or shutil.which("ros2") is None:
        pytest.skip(f"not installed here: {', '.join(missing) or 'ros2'} (ROS 2 from PyPI "
                    "wheels has no launch); test_launch_file.py checks the launch file")
    g = Graph(tmp_path / "logs")
    status = []
    g.node.create_subscription(DiagnosticStatus, "status",
                               lambda m: status.append(m.message), QOS_LATCHED_READER)
    proc = subprocess.Popen(["ros2", "launch", "quad_bringup", "fly.launch.py",
                             "duration:=5.0"], env=g.env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        wait_for(lambda: any(m.startswith("finished") for m in status), 120,
                 "the launched plant to finish its 5 s flight")
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0, out
    finally:
        if proc.poll() is None:
            proc.kill()
        g.close()

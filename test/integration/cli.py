"""Running the `ros2` subset (.venv/bin/ros2, installed by ./quad setup) from the tests."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

ROS2 = Path(sys.prefix) / "bin" / "ros2"


def is_subset(path: Path) -> bool:
    return path.is_file() and "QUAD_ROS2_SUBSET" in path.read_text(errors="replace")


# For the modules that test the subset: skipped where a real ros2cli is installed instead.
only_with_the_subset = pytest.mark.skipif(
    not is_subset(ROS2), reason=f"{ROS2} is not quad_ros2cli's launcher (a real ros2cli is "
                                "installed, so ./quad setup did not install the subset)")


def ros2(env, *args, timeout: float = 60.0) -> subprocess.CompletedProcess:
    res = subprocess.run([str(ROS2), *args], env=env, capture_output=True, text=True,
                         timeout=timeout, stdin=subprocess.DEVNULL, check=False)
    assert "Traceback" not in res.stderr, res.stderr
    return res


class Stream:
    """A long-running `ros2 ...` whose stdout is collected by a thread."""

    def __init__(self, env, *args):
        self.proc = subprocess.Popen([str(ROS2), *args], env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True,
                                     stdin=subprocess.DEVNULL)
        self.out: list = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.out.append(line)

    def text(self) -> str:
        return "".join(self.out)

    def interrupt(self, timeout: float = 20.0) -> tuple:
        """SIGINT, as Ctrl-C does; (exit code, stderr)."""
        self.proc.send_signal(signal.SIGINT)
        code = self.proc.wait(timeout)
        self._t.join(5)
        return code, self.proc.stderr.read()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)

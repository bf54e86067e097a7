"""How an executable of the graph ends its process (ROS-free: importing it loads no rclpy)."""
from __future__ import annotations

import os
import sys


def exit_process(code: int) -> None:
    """End the process with ``code`` once its output is flushed, skipping the interpreter's
    teardown.

    The caller has said everything the process has to say (its run folder written, its
    verdict printed), so ``code`` is the verdict. What the teardown would still do is
    destroy what the process hosted: a DDS participant, whose destruction can hang in the
    middleware while holding the GIL, where no watchdog thread can run (peers drop it at
    its lease, 3 s); rclpy objects after their context (a segfault); an engine's local
    cluster. None of that may change the exit code or hang the exit."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)

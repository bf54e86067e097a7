"""What the process environment must hold before rclpy starts, checked in one place.

rcl and Fast DDS fail late and loudly on a bad environment: an unset ``HOME`` is an
``RCLError`` from the logging set-up, a ``ROS_DOMAIN_ID`` above 232 a page of Fast DDS port
errors, an ``RMW_IMPLEMENTATION`` that is not installed exit 102. Every entry point (a node's
``ros2 run``, ``fly``, ``tune``, ``compare``, ``worker_graph``, the ``ros2`` subset) asks
:func:`check_ros_environment` first and turns its :class:`RosEnvironmentError` into one line
and exit 2. ROS-free: it reads the environment and the ament index only.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

# Fast DDS maps a domain to UDP ports 7400 + 250 * id + ...: ids above 232 overflow them.
MAX_DOMAIN_ID = 232
DEFAULT_RMW = "rmw_fastrtps_cpp"


class RosEnvironmentError(ValueError):
    """The environment cannot start a ROS 2 participant; the message says why."""


def check_domain_id(value, what: str = "ROS_DOMAIN_ID") -> int:
    """``value`` (an int or its text) as a domain id 0..MAX_DOMAIN_ID, or
    RosEnvironmentError."""
    text = str(value).strip()
    if not text.isdigit() or not 0 <= int(text) <= MAX_DOMAIN_ID:
        raise RosEnvironmentError(f"{what} {value!r}: a ROS_DOMAIN_ID is an integer "
                                  f"0..{MAX_DOMAIN_ID} (0..101 leaves room for many "
                                  f"participants)")
    return int(text)


def installed_rmws(env=None) -> set:
    """The RMW implementations on the ament index (resource type ``rmw_typesupport``, as
    rmw_implementation looks them up) of AMENT_PREFIX_PATH and this interpreter's prefix
    (where the PyPI wheels put theirs)."""
    env = os.environ if env is None else env
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    out = set()
    for p in prefixes:
        d = Path(p) / "share" / "ament_index" / "resource_index" / "rmw_typesupport"
        try:
            out.update(f.name for f in d.iterdir())
        except OSError:
            continue
    out.discard("rmw_implementation")
    return out


def ros_environment_problems(env=None) -> list:
    """Every reason ``env`` (default: this process's) cannot start rclpy, one line each."""
    env = os.environ if env is None else env
    problems = []
    if not any(env.get(k) for k in ("ROS_LOG_DIR", "ROS_HOME", "HOME")):
        problems.append("HOME is not set (rcl keeps its logs under $HOME/.ros; set HOME, "
                        "ROS_HOME or ROS_LOG_DIR)")
    domain = env.get("ROS_DOMAIN_ID", "")
    if domain.strip():
        try:
            check_domain_id(domain)
        except RosEnvironmentError as e:
            problems.append(str(e))
    rmw = env.get("RMW_IMPLEMENTATION", "").strip()
    if rmw:
        have = installed_rmws(env)
        if rmw not in have:
            problems.append(f"RMW_IMPLEMENTATION {rmw!r} is not installed (installed: "
                            f"{', '.join(sorted(have)) or 'none'})")
    return problems


def check_ros_environment(env=None) -> None:
    """RosEnvironmentError naming every problem of :func:`ros_environment_problems`."""
    problems = ros_environment_problems(env)
    if problems:
        raise RosEnvironmentError("; ".join(problems))


def exit_on_bad_environment(prog: str | None = None, env=None) -> None:
    """``<prog>: <reason>`` on stderr and exit 2 when ``env`` cannot start rclpy."""
    try:
        check_ros_environment(env)
    except RosEnvironmentError as e:
        print(f"{prog or os.path.basename(sys.argv[0]) or 'ros'}: {e}", file=sys.stderr)
        raise SystemExit(2) from None


def node_entry(module: str):
    """The console-script entry of the node module ``module``: the environment is checked
    before the module is imported, because importing rclpy already loads rcl, which ends
    the process with exit 102 and a multi-line log when RMW_IMPLEMENTATION names an RMW
    that is not installed. Then ``module.main(args)``."""
    def main(args=None):
        exit_on_bad_environment()
        import importlib
        return importlib.import_module(module).main(args)
    main.__qualname__ = f"node_entry({module!r})"
    main.module = module          # where a container finds the node's make_node
    return main

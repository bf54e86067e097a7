"""``ros2 run PKG EXECUTABLE [args...]``: the executable found through the ament index, as
ros2run finds it, then exec'd with the arguments as given (no rclpy needed)."""
from __future__ import annotations

import argparse
import os
import shlex
import sys

from quad_ros2cli.ament import executables, package_prefix


def add_arguments(p) -> None:
    p.add_argument("--prefix",
                   help="Prefix command, which should go before the executable. Command must "
                        "be wrapped in quotes if it contains spaces (e.g. --prefix 'gdb -ex "
                        "run --args').")
    p.add_argument("package_name", help="Name of the ROS package")
    p.add_argument("executable_name", help="Name of the executable")
    p.add_argument("argv", nargs=argparse.REMAINDER,
                   help="Pass arbitrary arguments to the executable")


def main(args):
    prefix = package_prefix(args.package_name)
    if prefix is None:
        return f"Package '{args.package_name}' not found"
    found = [p for p in executables(prefix, args.package_name)
             if os.path.basename(p) == args.executable_name]
    if not found:
        return "No executable found"
    if len(found) > 1:
        return "Multiple executables found:" + "".join(f"\n- {p}" for p in found)
    cmd = [found[0], *args.argv]
    if args.prefix:
        cmd = shlex.split(args.prefix) + cmd
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execvp(cmd[0], cmd)
    except OSError as e:
        return f"Cannot run '{cmd[0]}': {e.strerror}"

"""``ros2 pkg list | executables`` with ros2pkg's output (ros2cli: ros2pkg/verb/list.py,
ros2pkg/verb/executables.py, ros2pkg/api/__init__.py); no rclpy needed."""
from __future__ import annotations

import os

from quad_ros2cli.ament import executables, get_resources, package_prefix


def add_list_arguments(p) -> None:
    del p   # `ros2 pkg list` takes no arguments


def add_executables_arguments(p) -> None:
    p.add_argument("package_name", nargs="?", help="The package name")
    p.add_argument("--full-path", action="store_true", default=False,
                   help="Show full path of each executable")


def package_names() -> list:
    return sorted(get_resources("packages"))


def executable_lines(package_names_, full_path: bool = False) -> list:
    """ros2pkg's lines: ``PKG EXE`` (or the full path) per executable, packages sorted,
    each package's paths sorted; RuntimeError for a package that is not in the index."""
    lines = []
    for name in sorted(package_names_):
        prefix = package_prefix(name)
        if prefix is None:
            raise RuntimeError(f"Package '{name}' not found")
        for path in sorted(executables(prefix, name)):
            lines.append(path if full_path else f"{name} {os.path.basename(path)}")
    return lines


def list_main(args):
    del args
    for name in package_names():
        print(name)
    return 0


def executables_main(args):
    names = package_names() if args.package_name is None else [args.package_name]
    for line in executable_lines(names, args.full_path):
        print(line)
    return 0

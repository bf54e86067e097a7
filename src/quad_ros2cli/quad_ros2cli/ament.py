"""The ament index, as ament_index_python reads it, over the prefixes of this install.

A ROS install puts every package's prefix on AMENT_PREFIX_PATH. The ROS 2 wheels install
their packages (interfaces, ament index entries) into the Python environment instead, which
is not on AMENT_PREFIX_PATH, so ``sys.prefix`` (and ``sys.base_prefix``) come after it.
"""
from __future__ import annotations

import os
import sys

RESOURCE_INDEX = os.path.join("share", "ament_index", "resource_index")


def search_prefixes() -> list:
    """AMENT_PREFIX_PATH's existing prefixes in order, then the Python environment's."""
    out = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
           if p and os.path.exists(p)]
    for p in (sys.prefix, sys.base_prefix):
        if p not in out and os.path.isdir(os.path.join(p, RESOURCE_INDEX)):
            out.append(p)
    return out


def get_resources(resource_type: str = "packages") -> dict:
    """{resource name: prefix} of one resource type; the first prefix holding a name wins
    (files only, names starting with '.' skipped)."""
    resources: dict = {}
    for prefix in search_prefixes():
        path = os.path.join(prefix, RESOURCE_INDEX, resource_type)
        if not os.path.isdir(path):
            continue
        for name in os.listdir(path):
            if name.startswith(".") or os.path.isdir(os.path.join(path, name)):
                continue
            resources.setdefault(name, prefix)
    return resources


def package_prefix(package: str):
    """The first prefix whose ament index marks ``package``; None if there is none."""
    for prefix in search_prefixes():
        if os.path.isfile(os.path.join(prefix, RESOURCE_INDEX, "packages", package)):
            return prefix
    return None


def executables(prefix: str, package: str) -> list:
    """Executable files under <prefix>/lib/<package> (folders starting with '.' skipped),
    in ros2pkg's walk order."""
    out = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(prefix, "lib", package)):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for f in sorted(filenames):
            path = os.path.join(dirpath, f)
            if os.access(path, os.X_OK):
                out.append(path)
    return out

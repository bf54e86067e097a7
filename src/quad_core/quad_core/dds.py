"""The Fast DDS profile every node of the stack runs with, and where packages are installed.

The profile (share/quad_core/config/fastdds.xml) sets the reliability protocol's timing the
lockstep relies on; it is applied unless the environment names a profile already.
"""
from __future__ import annotations

import os
from pathlib import Path


def prefixes() -> list:
    return [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def package_prefix(package: str) -> Path:
    """The install prefix of ``package`` (raises LookupError with the search path)."""
    for p in prefixes():
        if (Path(p) / "share" / "ament_index" / "resource_index" / "packages"
                / package).exists():
            return Path(p)
    raise LookupError(f"package {package!r} not found in AMENT_PREFIX_PATH "
                      f"({os.environ.get('AMENT_PREFIX_PATH', '')!r}); "
                      f"did you source install/setup.bash?")


DDS_PROFILE_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"


def dds_profile() -> str | None:
    """The stack's Fast DDS profile (share/quad_core/config/fastdds.xml: the reliability
    protocol's timing, see the file), or None if quad_core is not installed."""
    try:
        path = package_prefix("quad_core") / "share" / "quad_core" / "config" / "fastdds.xml"
    except LookupError:
        return None
    return str(path) if path.exists() else None


def use_dds_profile(env: dict) -> dict:
    """Point ``env`` at the stack's Fast DDS profile unless it names one already."""
    if not env.get(DDS_PROFILE_VAR) and "fastrtps" in env.get("RMW_IMPLEMENTATION",
                                                             "rmw_fastrtps_cpp"):
        path = dds_profile()
        if path:
            env[DDS_PROFILE_VAR] = path
    return env


PUBLICATION_MODE_VAR = "RMW_FASTRTPS_PUBLICATION_MODE"


def publish_in_thread(env: dict) -> dict:
    """For a process whose nodes deliver to each other (the container): Fast DDS writes
    every sample in the publishing thread (``SYNCHRONOUS``), so a delivery to a reader of
    the same process is a call; rmw_fastrtps's default (``ASYNCHRONOUS``) hands each
    sample to a writer thread first, a thread switch per delivery. Interleaved 60 s
    composed flights: 9.8/8.4/8.3 -> 10.3/11.0/11.0 x real time; separate processes
    showed no gain (30 s flights: 7.6/6.3/7.7 -> 7.2/7.1/6.4), so their nodes keep the
    default. A mode ``env`` names already wins."""
    if "fastrtps" in env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"):
        env.setdefault(PUBLICATION_MODE_VAR, "SYNCHRONOUS")
    return env


DEFAULT_LEASE_S = 20.0     # Fast DDS's participant lease where a profile names none


def lease_s(env: dict) -> float:
    """s: how long a participant that says nothing stays known to its peers (the
    ``leaseDuration`` of the Fast DDS profile ``env`` names; Fast DDS's default without)."""
    import re
    path = env.get(DDS_PROFILE_VAR)
    try:
        text = Path(path).read_text() if path else ""
    except OSError:
        text = ""
    m = re.search(r"<leaseDuration>\s*<sec>(\d+)</sec>\s*<nanosec>(\d+)</nanosec>", text)
    return int(m.group(1)) + int(m.group(2)) * 1e-9 if m else DEFAULT_LEASE_S

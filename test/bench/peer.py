"""The peer of ``./quad bench peer``: RotorPy (test/bench/peer.lock) flying its SE3 controller
on the helix of our default flight, in its own virtual environment .venv-peer.

RotorPy never enters the stack's .venv (requirements.lock): :func:`ensure_venv` creates
.venv-peer from peer.lock on first use (again whenever peer.lock changes) and says why
when it cannot (offline, no such wheel): the section is then skipped with that reason.
:func:`flight_spec` reads the flight from our own definitions (the reference node's
parameters of the default config, the plant's duration, control period and start);
:func:`fly` runs peer_rotorpy.py in .venv-peer and returns the JSON it prints.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path
import shutil
import subprocess
import sys

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
LOCK = HERE / "peer.lock"
RUNNER = HERE / "peer_rotorpy.py"
VENV = ROOT / ".venv-peer"
STAMP = ".peer.sha256"
# What pip says when it cannot reach an index (offline, no DNS, refused, timed out).
_NETWORK = re.compile(r"Connection refused|Temporary failure in name resolution|Name or "
                      r"service not known|Network is unreachable|No route to host|timed out|"
                      r"Failed to establish a new connection")
VEHICLE = "crazyflie"          # RotorPy's example vehicle (rotorpy.vehicles.crazyflie_params)


def lock_pins(text: str) -> dict:
    """{name (lower case, '_' as '-'): version} of a lock file's ``name==version`` lines;
    ValueError for any other line (comments and blank lines aside)."""
    pins = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, ver = line.partition("==")
        if not sep or not name.strip() or not ver.strip() or any(c in ver for c in "<>=!~;, "):
            raise ValueError(f"not pinned with ==: {line!r}")
        pins[name.strip().lower().replace("_", "-")] = ver.strip()
    return pins


def python_of(venv: Path) -> Path:
    return venv / "bin" / "python"


def clean_env() -> dict:
    """The environment without the stack's Python and ROS paths: nothing of the workspace
    (install/ on PYTHONPATH, the ament index) reaches .venv-peer, its pip or RotorPy."""
    return {k: v for k, v in os.environ.items()
            if k not in ("PYTHONPATH", "VIRTUAL_ENV", "AMENT_PREFIX_PATH")}


def ensure_venv(venv: Path = VENV, lock: Path = LOCK, timeout: float = 900.0):
    """(python of ``venv``, None) once ``venv`` holds exactly ``lock``'s packages, else
    (None, why not). Creates or re-installs it only when ``lock`` changed since."""
    want = hashlib.sha256(lock.read_bytes()).hexdigest()
    stamp = venv / STAMP
    py = python_of(venv)
    if py.exists() and stamp.exists() and stamp.read_text().strip() == want:
        return py, None
    print(f"bench: creating {venv} with the pinned packages of {lock.name} (once)",
          file=sys.stderr, flush=True)

    def failed(what: str, p: subprocess.CompletedProcess | None, err: str = ""):
        text = err or ((p.stderr or "") + (p.stdout or "") if p else "")
        lines = [ln.strip() for ln in text.splitlines() if ln.strip()
                 and not ln.startswith("WARNING: Location")]
        why = f"{what} failed: {lines[-1] if lines else 'no output'}"
        net = next((m.group(0) for ln in lines for m in [_NETWORK.search(ln)] if m), None)
        return None, why + (f" (the package index did not answer: {net})" if net else "")

    try:
        if not py.exists():
            p = subprocess.run([sys.executable, "-m", "venv", "--clear", str(venv)],
                               env=clean_env(), capture_output=True, text=True, timeout=300)
            if p.returncode:
                shutil.rmtree(venv, ignore_errors=True)
                return failed(f"python -m venv {venv}", p)
        stamp.unlink(missing_ok=True)
        # The stack's thread limits do not reach pip; its own network timeouts are short so
        # that an offline machine answers within minutes.
        p = subprocess.run([str(py), "-m", "pip", "install", "--quiet",
                            "--disable-pip-version-check", "--no-deps", "--timeout", "30",
                            "--retries", "2", "-r", str(lock)],
                           env=clean_env(), capture_output=True, text=True, timeout=timeout)
        if p.returncode:
            return failed(f"pip install -r {lock.name}", p)
        p = subprocess.run([str(py), "-c", "import rotorpy.environments, "
                            "rotorpy.controllers.quadrotor_control"],
                           env=clean_env(), capture_output=True, text=True, timeout=300)
        if p.returncode:
            return failed("import rotorpy", p)
    except subprocess.TimeoutExpired as e:
        return None, f"{' '.join(map(str, e.cmd[:4]))} ... did not finish in {e.timeout:.0f} s"
    except OSError as e:
        return None, f"{e}"
    stamp.write_text(want + "\n")
    return py, None


def flight_spec(duration: float, config: str = "tuned", seed: int = 0) -> dict:
    """The flight the peer flies, from our own definitions: the helix the reference node
    builds from ``config`` (quad_trajectory.trajectory_node.build of its merged
    parameters), the plant's control period and start; ``duration`` s (the bench's)."""
    from dataclasses import fields
    from quad_bringup.preflight import merged_values
    from quad_core.contract import PLANT, REFERENCE
    from quad_trajectory.trajectories import Helix
    from quad_trajectory.trajectory_node import build
    traj = build(merged_values(REFERENCE, config))
    if type(traj) is not Helix:
        raise ValueError(f"the {config} configuration flies {type(traj).__name__}, "
                         "not the helix the peer's trajectory maps")
    plant = merged_values(PLANT, config)
    helix = {f.name: getattr(traj, f.name) for f in fields(Helix)}
    helix["center"] = list(helix["center"])
    return {"helix": helix, "duration": float(duration),
            "control_period": float(plant["control_period"]),
            "initial_position": [float(v) for v in plant["initial_position"]],
            "vehicle": VEHICLE, "seed": int(seed)}


def fly(python: Path, spec: dict, timeout: float = 1800.0) -> dict:
    """One RotorPy flight in ``python`` (.venv-peer's): the JSON peer_rotorpy.py prints."""
    p = subprocess.run([str(python), str(RUNNER), json.dumps(spec)], env=clean_env(),
                       capture_output=True, text=True, timeout=timeout)
    if p.returncode:
        tail = " | ".join(p.stderr.strip().splitlines()[-3:])
        raise RuntimeError(f"peer_rotorpy.py exited {p.returncode}: {tail}")
    return json.loads(p.stdout.strip().splitlines()[-1])

"""Running the launcher (``fly``) as a user does, from the tests: separate processes,
real run folders."""
from __future__ import annotations

import json
import subprocess
import sys


def _cmd(tmp_path, name, *args):
    return [sys.executable, "-m", "quad_bringup.launcher", "--runs-dir", str(tmp_path),
            "--name", name, "--quiet", *args]


def _result(p, tmp_path, name):
    run = tmp_path / name
    return p, run, json.loads((run / "summary.json").read_text())


def fly(tmp_path, name, *args, timeout=600):
    p = subprocess.run(_cmd(tmp_path, name, *args), capture_output=True, text=True,
                       timeout=timeout)
    return _result(p, tmp_path, name)


def fly_at_once(tmp_path, names, *args, timeout=600):
    """Several launches started together, as two users (or CI and a user) would."""
    procs = {n: subprocess.Popen(_cmd(tmp_path, n, *args), stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True) for n in names}
    out = {}
    for n, p in procs.items():
        stdout, stderr = p.communicate(timeout=timeout)
        done = subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr)
        out[n] = _result(done, tmp_path, n)
    return out

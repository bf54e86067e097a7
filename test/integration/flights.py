"""Running the launcher (``fly``) as a user does, from the tests: separate processes,
real run folders."""
from __future__ import annotations

from contextlib import contextmanager
import json
from pathlib import Path
import subprocess
import sys

from harness import wait_for
from quad_bringup.graph import domain_claim_fds, graph_env, pick_domain_id, release_domain_id
from quad_core.dds import DDS_PROFILE_VAR

TOOLS = Path(__file__).parent / "tools"


def _cmd(tmp_path, name, *args):
    return [sys.executable, "-m", "quad_bringup.launcher", "--runs-dir", str(tmp_path),
            "--name", name, "--quiet", *args]


def _result(p, tmp_path, name):
    run = tmp_path / name
    return p, run, json.loads((run / "summary.json").read_text())


@contextmanager
def cpu_hogs(n: int = 2):
    """``n`` CPU-bound processes beside the test, for as long as the block runs."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for h in hogs:
            h.kill()
            h.wait()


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


def launch(tmp_path, name, domain, *args, profile=None):
    """fly as its own process (``python -m quad_bringup.launcher``, so its pid is the
    launcher's) in ``domain``; ``profile``: a Fast DDS profile instead of the stack's."""
    env = graph_env(domain)
    if profile is not None:
        env[DDS_PROFILE_VAR] = str(profile)
    return subprocess.Popen(
        [sys.executable, "-m", "quad_bringup.launcher", "--runs-dir", str(tmp_path), "--name",
         name, "--no-plots", "--domain-id", str(domain), *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        pass_fds=domain_claim_fds(env))


def processes_in_domain(domain: int, exe: bytes = b"/lib/quad_") -> list:
    """Pids of this project's node processes (``exe`` in the command line, e.g.
    b"/lib/quad_sim/plant") running with ROS_DOMAIN_ID=domain."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            env = (d / "environ").read_bytes().split(b"\0")
            cmd = (d / "cmdline").read_bytes()
        except OSError:
            continue
        if f"ROS_DOMAIN_ID={domain}".encode() in env and exe in cmd:
            out.append(int(d.name))
    return out


def node_pid(exe: bytes, domain: int) -> int | None:
    """The pid of this project's node ``exe`` (e.g. b"/lib/quad_sim/plant") in ``domain``."""
    pids = processes_in_domain(domain, exe)
    return pids[0] if pids else None


def summary(tmp_path, name) -> dict:
    return json.loads((tmp_path / name / "summary.json").read_text())


def under_way(tmp_path, name) -> bool:
    """flight.csv of the run has its first rows (the flight is flying)."""
    csv = tmp_path / name / "flight.csv"
    return csv.exists() and csv.read_text().count("\n") > 1


def fly_with_intruder(tmp_path, name, *intruder_args, fly_args=("--duration", "60")):
    """A flight (60 s by default) with a foreign node (tools/intruder.py, given
    ``intruder_args``) publishing on its topics for 2 s from 1 s of simulated time on:
    (exit code, stderr, run folder, summary). The intruder listens before the graph
    starts, so it is there mid-flight however fast the flight is."""
    domain = pick_domain_id()
    ready = tmp_path / f"{name}.intruder-listens"
    intruder = None
    try:
        env = graph_env(domain)
        intruder = subprocess.Popen(
            [sys.executable, str(TOOLS / "intruder.py"), "--seconds", "2", "--after", "1.0",
             "--ready-file", str(ready), "--max-wait", "240", *intruder_args],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: ready.exists() or intruder.poll() is not None, 120,
                 "the intruder to listen")
        launcher = subprocess.Popen(
            [sys.executable, "-m", "quad_bringup.launcher", "--runs-dir", str(tmp_path), "--name",
             name, "--quiet", "--no-plots", "--domain-id", str(domain), *fly_args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        out, err = launcher.communicate(timeout=300)
        i_out, i_err = intruder.communicate(timeout=60)
    finally:
        if intruder is not None and intruder.poll() is None:   # the flight failed first
            intruder.kill()
            intruder.wait()
        release_domain_id(domain)
    assert intruder.returncode == 0, (i_out, i_err)
    assert "sent" in i_out
    run = tmp_path / name
    return launcher.returncode, err, run, json.loads((run / "summary.json").read_text())

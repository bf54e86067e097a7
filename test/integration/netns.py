"""Two "hosts" on this machine: Linux network namespaces joined by a veth pair, no root.

Host A and host B are each a network namespace with a mount namespace of its own, inside one
user namespace the calling user owns (``unshare -r``), so an unprivileged user can build
them (tested as uid 65534 too)::

    caller (host namespace)        host A  10.77.0.1/24 on va        host B  10.77.0.2/24 on vb
      nsenter -t PID -U -n -m  ->  lo up, its own /sys  <-- veth -->  lo up, its own /sys,
                                   the machine's /dev/shm             a private /dev/shm

Host B gets a private tmpfs on /dev/shm, as a second machine has its own; both get a
multicast route on their veth end (``224.0.0.0/4``), as on a LAN. (Fast DDS 2.14 does not
need the private /dev/shm to keep its traffic on the veth: it tells hosts apart by their
IPv4 addresses and uses shared memory only within one; test_netns.py measures it.)

The *root* of the experiment (``python netns.py root``, started by :class:`TwoHosts` under
``unshare -r -n -m``) is host A's first process: it builds host B, the veth pair and the
routes, prints ``ready <pid of B's holder>`` and holds the namespaces until its stdin closes.
Commands run in a host from the caller's namespace through ``nsenter -t PID -U -n -m
--preserve-credentials``, which execs the command: the Popen returned *is* the command
(signals reach it, its exit code is the command's).

    import netns
    ok, why = netns.available()                 # (False, "why not") where it cannot be done
    with netns.TwoHosts() as net:
        env_b = net.ros_env("B", graph_env(domain))     # + ROS_STATIC_PEERS=10.77.0.1
        worker = net.popen("B", [plant, "--ros-args", ...], env=env_b)
        before = net.counters("A")                      # va's rx/tx bytes and packets
        r = net.run("A", [sys.executable, "probe.py"], env=net.ros_env("A", env_a))
        grew = net.counters("A")["rx_bytes"] - before["rx_bytes"]
        code = net.stop(worker)                         # SIGINT, wait, exit code

Whatever ``popen`` starts gets SIGTERM if the caller dies (PR_SET_PDEATHSIG, when started
from the main thread), so does the root; :meth:`TwoHosts.close` SIGINTs, then kills, what is
still running and ends the root; the namespaces go with their last process.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

SUBNET = "10.77.0"
ADDR = {"A": f"{SUBNET}.1", "B": f"{SUBNET}.2"}
DEV = {"A": "va", "B": "vb"}
PREFIX = 24
MULTICAST = "224.0.0.0/4"


def _die_with_parent() -> None:
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


# --- the root, in host A ------------------------------------------------------------------

def _sh(*cmd: str) -> None:
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if r.returncode:
        raise RuntimeError(f"{' '.join(cmd)}: exit {r.returncode}: {r.stdout.strip()}")


def _root(private_shm: bool = True) -> int:
    """Host A's first process (in the new user, network and mount namespaces)."""
    b = None
    try:
        _sh("ip", "link", "set", "lo", "up")
        # /sys shows the network namespace of whoever mounted it: give each host its own,
        # where the kernel lets us (not under a container's masked /sys; counters() does
        # not need it).
        subprocess.run(["mount", "-t", "sysfs", "sysfs", "/sys"], stderr=subprocess.DEVNULL)
        # Host B: a holder process in a network and a mount namespace of its own, set up
        # before it execs (its /sys, its /dev/shm), then holding them.
        setup = "{ mount -t sysfs sysfs /sys 2>/dev/null || true; }"
        if private_shm:
            setup += " && mount -t tmpfs -o mode=1777 tmpfs /dev/shm"
        b = subprocess.Popen(
            ["unshare", "-n", "-m", "--propagation", "private", "--", "sh", "-c",
             f"{setup} && echo ok && exec sleep infinity"],
            stdout=subprocess.PIPE, text=True, preexec_fn=_die_with_parent)
        if b.stdout.readline().strip() != "ok":
            raise RuntimeError(f"host B's namespaces: exit {b.wait()}")
        _sh("ip", "link", "add", DEV["A"], "type", "veth", "peer", "name", DEV["B"])
        _sh("ip", "link", "set", DEV["B"], "netns", str(b.pid))
        in_b = ("nsenter", "-t", str(b.pid), "-n")
        for pre, host in (((), "A"), (in_b, "B")):
            _sh(*pre, "ip", "link", "set", "lo", "up")
            _sh(*pre, "ip", "addr", "add", f"{ADDR[host]}/{PREFIX}", "dev", DEV[host])
            _sh(*pre, "ip", "link", "set", DEV[host], "up")
            _sh(*pre, "ip", "route", "add", MULTICAST, "dev", DEV[host])
        print(f"ready {b.pid}", flush=True)
        sys.stdin.read()                     # hold until the caller closes our stdin
        return 0
    except Exception as e:                   # noqa: BLE001 -- reported to the caller
        print(f"error {e}", flush=True)
        return 1
    finally:
        if b is not None and b.poll() is None:
            b.kill()
            b.wait()


# --- the caller's side --------------------------------------------------------------------

class TwoHosts:
    """Host A and host B (see the module's docstring). Use as a context manager."""

    def __init__(self, private_shm: bool = True, timeout: float = 10.0):
        self.addr = dict(ADDR)
        self.dev = dict(DEV)
        self.procs: list = []
        self._lock = threading.Lock()
        cmd = ["unshare", "-r", "-n", "-m", "--propagation", "private", "--",
               sys.executable, str(Path(__file__).resolve()), "root"]
        if not private_shm:
            cmd.append("--shared-shm")
        self._root = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True,
                                      preexec_fn=_maybe_die_with_parent())
        line = _readline(self._root, timeout)
        if not line.startswith("ready "):
            try:
                self._root.wait(2)
                err = self._root.stderr.read().strip()
            except subprocess.TimeoutExpired:
                err = ""
            self.close()
            raise RuntimeError(f"could not build the two hosts: "
                               f"{line.strip() or err or 'no answer'} "
                               f"(exit {self._root.poll()})")
        self.pid = {"A": self._root.pid, "B": int(line.split()[1])}

    # commands
    def command(self, host: str, cmd: list) -> list:
        """``cmd`` as run in ``host`` ("A" or "B") from the calling namespace."""
        return ["nsenter", "-t", str(self.pid[host]), "-U", "-n", "-m",
                "--preserve-credentials", "-W", os.getcwd(), "--", *map(str, cmd)]

    def popen(self, host: str, cmd: list, env: dict | None = None, **kw) -> subprocess.Popen:
        """Start ``cmd`` in ``host`` with ``env`` (default: this process's); the keyword
        arguments go to Popen (stdout, stderr, text, ...). Stopped by :meth:`close`."""
        kw.setdefault("stdin", subprocess.DEVNULL)
        kw.setdefault("preexec_fn", _maybe_die_with_parent())
        p = subprocess.Popen(self.command(host, cmd), env=env, **kw)
        with self._lock:
            self.procs.append(p)
        return p

    def run(self, host: str, cmd: list, env: dict | None = None,
            timeout: float = 30.0) -> subprocess.CompletedProcess:
        """Run ``cmd`` in ``host`` to its end; output captured as text."""
        p = self.popen(host, cmd, env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       text=True)
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
            raise
        return subprocess.CompletedProcess(p.args, p.returncode, out, err)

    def ros_env(self, host: str, env: dict) -> dict:
        """``env`` (e.g. quad_bringup.graph.graph_env's: ROS_DOMAIN_ID, LOCALHOST discovery,
        the stack's Fast DDS profile) for a ROS graph on ``host`` that also discovers the
        other host: ROS_STATIC_PEERS = the other host's address. LOCALHOST stays, so nothing
        is multicast; ROS_LOCALHOST_ONLY (deprecated) would override both and is dropped."""
        env = dict(env)
        env.pop("ROS_LOCALHOST_ONLY", None)
        env["ROS_STATIC_PEERS"] = self.addr["B" if host == "A" else "A"]
        return env

    # counters
    def counters(self, host: str, dev: str | None = None) -> dict:
        """The kernel's counters of interface ``dev`` (default: the host's veth end; "lo"
        for loopback) as seen in ``host``: rx_bytes, rx_packets, tx_bytes, tx_packets
        (the numbers /sys/class/net/<dev>/statistics/ holds in that namespace, read from
        /proc/<pid>/net/dev, so no process has to be started for it)."""
        dev = dev or self.dev[host]
        for line in Path(f"/proc/{self.pid[host]}/net/dev").read_text().splitlines()[2:]:
            name, _, rest = line.partition(":")
            if name.strip() == dev:
                f = [int(x) for x in rest.split()]
                return {"rx_bytes": f[0], "rx_packets": f[1],
                        "tx_bytes": f[8], "tx_packets": f[9]}
        raise LookupError(f"no interface {dev!r} in host {host}")

    # shutdown
    def stop(self, p: subprocess.Popen, timeout: float = 10.0) -> int | None:
        """SIGINT ``p``, wait up to ``timeout``; SIGKILL it if it hangs. Its exit code, or
        None if it had to be killed."""
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
        try:
            return p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            return None

    def close(self) -> None:
        with self._lock:
            procs, self.procs = self.procs, []
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 5.0
        for p in procs:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        try:
            self._root.stdin.close()         # the root lets go of the namespaces
        except OSError:
            pass
        try:
            self._root.wait(5)
        except subprocess.TimeoutExpired:
            self._root.kill()
            self._root.wait()
        for f in (self._root.stdout, self._root.stderr):
            f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _maybe_die_with_parent():
    # PDEATHSIG fires when the *thread* that forked exits: only from the main thread.
    return _die_with_parent if threading.current_thread() is threading.main_thread() else None


def _readline(p: subprocess.Popen, timeout: float) -> str:
    box = []
    t = threading.Thread(target=lambda: box.append(p.stdout.readline()), daemon=True)
    t.start()
    t.join(timeout)
    if not box:
        p.kill()
        t.join(5)
        return box[0] if box else f"no answer within {timeout} s"
    return box[0]


class Peer:
    """A process in one of the hosts; its stdout lines are collected as they come."""

    def __init__(self, net, host: str, cmd: list, env: dict):
        self.net, self.host = net, host
        self.proc = net.popen(host, cmd, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
        self.lines: list = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def said(self, prefix: str):
        return next((x for x in list(self.lines) if x.startswith(prefix)), None)

    def wait(self, prefix: str, timeout: float) -> str:
        def seen():
            line = self.said(prefix)
            if line is None and self.proc.poll() is not None:
                self._reader.join(2)
                raise AssertionError(f"host {self.host}: exit {self.proc.returncode} before "
                                     f"{prefix!r}:\n{self.output()}")
            return line
        try:
            return _wait_for(seen, timeout, f"{prefix!r} from host {self.host}")
        except AssertionError as e:
            raise AssertionError(f"{e}\n{self.output()}") from None

    def stop(self) -> int | None:
        """SIGINT, then its exit code (None if it had to be killed)."""
        code = self.net.stop(self.proc)
        self._reader.join(5)
        return code

    def output(self) -> str:
        return "\n".join(self.lines[-40:])


def _wait_for(predicate, timeout: float, what: str):
    # Imported when first needed: the hosts run this file as a script, without the harness.
    from harness import wait_for
    return wait_for(predicate, timeout, what)


_AVAILABLE: tuple | None = None


def available() -> tuple:
    """``(True, "")`` if two hosts can be built here, else ``(False, why)``. Builds them
    once (and a command in each that sees its own address) and caches the answer."""
    global _AVAILABLE
    if _AVAILABLE is None:
        _AVAILABLE = _probe()
    return _AVAILABLE


def _probe() -> tuple:
    for tool in ("unshare", "nsenter", "ip"):
        if shutil.which(tool) is None:
            return False, f"no {tool!r} on PATH"
    try:
        with TwoHosts() as net:
            for host in ("A", "B"):
                r = net.run(host, ["ip", "-o", "-4", "addr", "show", "dev", net.dev[host]],
                            timeout=10)
                if r.returncode or net.addr[host] not in r.stdout:
                    return False, (f"host {host}: 'ip addr' gave exit {r.returncode}: "
                                   f"{(r.stdout + r.stderr).strip()}")
    except (OSError, RuntimeError, subprocess.SubprocessError) as e:
        return False, f"network namespaces cannot be made here: {e}"
    return True, ""


if __name__ == "__main__":
    if sys.argv[1:2] == ["root"]:
        sys.exit(_root(private_shm="--shared-shm" not in sys.argv))
    ok, why = available()
    print("available" if ok else f"not available: {why}")
    sys.exit(0 if ok else 1)

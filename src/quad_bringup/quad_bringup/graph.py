"""Starting and stopping node processes the way ``ros2 run`` would (no ros2cli needed).

Executables are resolved through the ament index (AMENT_PREFIX_PATH), as ros2cli does:
``<prefix>/lib/<package>/<executable>``. Each graph gets its own ROS_DOMAIN_ID and
localhost-only discovery, so runs on one machine never see each other.
"""
from __future__ import annotations

import fcntl
import os
import random
import signal
import subprocess
import threading
import time
from pathlib import Path

from quad_core.contract import (ATTITUDE_LOOP, DEFAULT_LOOPS, ESTIMATOR, ESTIMATORS, LOOPS,
                                PLANT, POSITION_LOOP, REFERENCE, loop, loop_names,
                                loop_of_node)
from quad_core.dds import package_prefix, use_dds_profile


def graph_nodes(position: str = DEFAULT_LOOPS[POSITION_LOOP],
                attitude: str = DEFAULT_LOOPS[ATTITUDE_LOOP], estimator: str = "") -> tuple:
    """The graph of Figure 2 with the given loops (and the state estimator ``estimator``,
    one of ESTIMATORS, or none): (package, executable, node name) of each node, in the
    order they are started. ValueError for an unknown loop or estimator."""
    p, a = loop(POSITION_LOOP, position), loop(ATTITUDE_LOOP, attitude)
    nodes = (("quad_sim", "plant", PLANT), ("quad_trajectory", "reference", REFERENCE),
             (p.package, p.executable, p.node), (a.package, a.executable, a.node))
    if estimator and estimator not in ESTIMATORS:
        raise ValueError(f"no estimator {estimator!r} (one of {', '.join(ESTIMATORS)})")
    return nodes + ((("quad_estimator", "estimator", ESTIMATOR),) if estimator else ())


NODES = graph_nodes()            # the study's graph: backstepping + LPV-MPC
STUDY_PACKAGES = {"quad_sim", "quad_trajectory"} | {lp.package for lp in LOOPS if lp.study}


def find_executable(package: str, executable: str) -> Path:
    path = package_prefix(package) / "lib" / package / executable
    if not path.exists():
        raise LookupError(f"no executable {executable!r} in package {package!r}")
    return path


def config_file(package: str, name: str) -> Path:
    """``share/<package>/config/<name>.yaml``, or ``name`` itself if it is a file path. A
    loop that is not the study's has no ``paper`` preset: it flies its ``tuned`` one."""
    if name.endswith((".yaml", ".yml")) and Path(name).exists():
        return Path(name)
    if name == "paper" and package not in STUDY_PACKAGES:
        name = "tuned"
    path = package_prefix(package) / "share" / package / "config" / f"{name}.yaml"
    if not path.exists():
        raise LookupError(f"no config {name!r} for {package} ({path})")
    return path


def node_spec(package: str, config: str | None, params: dict | None = None,
              namespace: str = "", params_files=()) -> dict:
    """How one node of the graph is started: its params files (its package's config, then
    the extra ones), ``-p`` values (as the command line writes them), namespace and
    remappings. :func:`node_args` renders it for ``ros2 run``, the launch file
    (share/quad_bringup/launch/fly.launch.py) for ``ros2 launch``."""
    files = [str(config_file(package, config))] if config else []
    files += [str(Path(f).resolve()) for f in params_files]
    values = {k: str(v) for k, v in (params or {}).items()}
    # Every node runs on the plant's clock. The plant is that clock: it stamps what it sends
    # with its own simulated time and does not take its own /clock back (one callback per
    # step saved on the lockstep's critical path); the others' clocks follow the stamps of
    # the steps they take (quad_core.step_clock), without a /clock subscription either.
    values["use_sim_time"] = "false" if package == "quad_sim" else "true"
    # /clock is global in ROS; vehicles sharing a graph each get their own clock
    # (<ns>/clock, for the node itself and any use_sim_time node in that namespace).
    remap = [("/clock", "clock")] if namespace else []
    return {"package": package, "params_files": files, "params": values,
            "namespace": namespace, "remappings": remap}


# The launch file's arguments, their defaults and what they mean.
LAUNCH_ARGUMENTS = (
    ("config", "tuned", "parameter preset of every node: tuned or paper (or a params file)"),
    ("mode", "", "the plant's mode: lockstep or realtime (default: the preset's)"),
    ("namespace", "", "namespace of the whole graph, e.g. /quad1"),
    ("gains", "", "a gains params file for the loops (what ./quad tune writes)"),
    ("duration", "", "flight duration, s (default: the preset's)"),
    ("position", DEFAULT_LOOPS[POSITION_LOOP], "position loop: "
     + ", ".join(loop_names(POSITION_LOOP))),
    ("attitude", DEFAULT_LOOPS[ATTITUDE_LOOP], "attitude loop: "
     + ", ".join(loop_names(ATTITUDE_LOOP))),
    ("estimator", "", "state estimator in the loop: " + ", ".join(ESTIMATORS)
     + " (default: none, the controllers get the plant's state)"),
    ("compose", "false", "true: all the nodes in one process and executor (quad_bringup "
     "container), as ./quad fly --compose"),
)


def launch_nodes(config: str = "tuned", mode: str = "", namespace: str = "", gains: str = "",
                 duration: str = "", position: str = DEFAULT_LOOPS[POSITION_LOOP],
                 attitude: str = DEFAULT_LOOPS[ATTITUDE_LOOP], estimator: str = "",
                 compose: str = "false") -> list:
    """The launch_ros ``Node`` arguments of the graph, from the same :func:`node_spec` as
    ``./quad fly`` (which adds only what its recorder needs: autostart false, record_window).
    Each value has the type its node declares (as ./quad fly's, by quad_bringup.preflight,
    which also refuses a bad one before anything starts: duration:=30 is the double 30.0).
    ``compose`` "true": one Node, the container holding them all (:func:`container_node`)."""
    if compose not in ("true", "false"):
        raise ValueError(f"compose:={compose!r}: true or false")
    import yaml
    from quad_bringup.preflight import estimator_overrides, merged_values
    plant = {}
    if mode:
        plant["mode"] = mode
    if duration:
        plant["duration"] = duration
    given_to = {PLANT: plant}
    if estimator:
        given_to[ESTIMATOR] = estimator_overrides(config, plant)
    out = []
    for package, executable, node in graph_nodes(position, attitude, estimator):
        given = given_to.get(node)
        spec = node_spec(package, config, given, namespace, gains_files(gains, node))
        typed = merged_values(node, config, gains_files(gains, node), given)
        values = {k: typed[k] if k in typed else yaml.safe_load(v)
                  for k, v in spec["params"].items()}
        out.append({"package": package, "executable": executable,
                    "namespace": namespace or None, "output": "screen",
                    "parameters": [*spec["params_files"], values],
                    "remappings": spec["remappings"]})
    return [container_node(out)] if compose == "true" else out


def container_node(nodes: list) -> dict:
    """The launch_ros ``Node`` arguments of one container holding ``nodes`` (launch_ros
    ``Node`` arguments): each node's parameters, namespace and remappings as its own
    ``--ros-args`` of ``container --node PACKAGE EXECUTABLE``."""
    from quad_bringup.launcher import rcl_text
    args = []
    for n in nodes:
        args += ["--node", n["package"], n["executable"], "--ros-args"]
        for p in n["parameters"]:
            if isinstance(p, str):
                args += ["--params-file", p]
            else:
                args += [a for k, v in p.items() for a in ("-p", f"{k}:={rcl_text(v)}")]
        if n["namespace"]:
            args += ["-r", f"__ns:={n['namespace']}"]
        args += [a for x, y in n["remappings"] for a in ("-r", f"{x}:={y}")]
    return {"package": "quad_bringup", "executable": "container", "output": "screen",
            "arguments": args}


def start_graph(nodes, config: str | None, env: dict, log_dir: Path | None = None,
                params: dict | None = None, compose: bool = False) -> list:
    """Start ``nodes`` ((package, executable, node name) triples, e.g. :func:`graph_nodes`)
    as ``ros2 run`` would: each with its package's ``config`` and ``params[node]`` as ``-p``
    values; with ``compose`` all in one container. Returns their :class:`Process` es."""
    params = params or {}
    specs = [(pkg, exe, node_args(pkg, config, params.get(node))) for pkg, exe, node in nodes]
    return spawn_graph(specs, env, log_dir, compose,
                       names=[f"{pkg}_{exe}" for pkg, exe, _ in nodes])


def gains_files(gains: str, node: str) -> list:
    """[gains] if the gains params file ``gains`` is for ``node``: it has an entry for that
    node's name, or a ``/**`` entry and the node is a position loop (a file of the study's
    k1..k6 gains)."""
    if not gains:
        return []
    lp = loop_of_node(node)
    position_loop = lp is not None and lp.role == POSITION_LOOP
    import yaml
    try:
        keys = {str(k) for k in (yaml.safe_load(Path(gains).read_text()) or {})}
    except (OSError, yaml.YAMLError, TypeError, AttributeError):
        return [gains] if position_loop else []     # preflight says what is wrong with it
    named = any(k in (node, "/" + node) or k.endswith("/" + node) for k in keys)
    return [gains] if named or (position_loop and "/**" in keys) else []


def node_args(package: str, config: str | None, params: dict | None = None,
              namespace: str = "", params_files=()) -> list:
    """``--ros-args`` for one node, the way ``ros2 run PKG EXE --ros-args ...`` takes them."""
    spec = node_spec(package, config, params, namespace, params_files)
    args = []
    for f in spec["params_files"]:
        args += ["--params-file", f]
    for k, v in spec["params"].items():
        args += ["-p", f"{k}:={v}"]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    for a, b in spec["remappings"]:
        args += ["-r", f"{a}:={b}"]
    return args


_DOMAIN_LOCKS: dict = {}


def pick_domain_id() -> int:
    """A ROS_DOMAIN_ID in 1..101 not used by another of our graphs on this machine.

    Each id has a lock file under /tmp; holding an flock on it claims the id. The kernel
    drops the lock when its holder exits, however it exits, so a crashed launcher never
    leaves an id taken, and two launchers can never both win one id."""
    ids = list(range(1, 102))
    random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
    for i in ids:
        if i in _DOMAIN_LOCKS:
            continue
        fd = os.open(f"/tmp/quad_domain_{i}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        if _held_by_other_pid(fd):
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())     # who holds it, for people
        _DOMAIN_LOCKS[i] = fd
        return i
    raise RuntimeError("no free ROS_DOMAIN_ID in 1..101 (all held by other quad graphs)")


def _held_by_other_pid(fd: int) -> bool:
    """A lock file naming a live process other than this one (a pid-file claim by an older
    launcher that does not flock) is taken too."""
    try:
        pid = int(os.pread(fd, 32, 0) or b"0")
        if pid in (0, os.getpid()):
            return False
        os.kill(pid, 0)
        return True
    except PermissionError:
        return True
    except (ValueError, ProcessLookupError):
        return False


def domain_claim_fds(env: dict) -> tuple:
    """What a process started with ``env`` inherits so that this process's claim on its
    ROS_DOMAIN_ID (:func:`pick_domain_id`) lasts until that process has exited too: the
    lock file's descriptor (an flock belongs to the open file, which every inheriting
    process shares; the kernel drops it when the last of them closes it). A node that
    outlives its launcher by a moment (PR_SET_PDEATHSIG's SIGTERM still being handled)
    then keeps the next graph out of its domain. () when this process claims no such id."""
    try:
        fd = _DOMAIN_LOCKS.get(int(env.get("ROS_DOMAIN_ID", "")))
    except ValueError:
        return ()
    return () if fd is None else (fd,)


def release_domain_id(i: int) -> None:
    """Let go of a claimed id: its lock file no longer names this process (which may go
    on living and claiming other ids), and the flock goes with the last process holding
    it (:func:`domain_claim_fds`)."""
    fd = _DOMAIN_LOCKS.pop(i, None)
    if fd is not None:
        try:
            os.ftruncate(fd, 0)
        finally:
            os.close(fd)


def rss_mb(pid: int | None = None) -> float:
    """Resident set size of a process (default: this one) in MiB; NaN once it is gone."""
    try:
        for line in Path(f"/proc/{pid or os.getpid()}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError, ValueError):
        pass
    return float("nan")


def cpu_s(pid: int | None = None) -> float:
    """User + system CPU seconds a process (default: this one, all threads) has used so
    far; NaN once it is gone."""
    try:
        fields = Path(f"/proc/{pid or os.getpid()}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (FileNotFoundError, ProcessLookupError, ValueError, IndexError):
        return float("nan")


def graph_env(domain_id: int, base: dict | None = None,
              discovery: str | None = "LOCALHOST") -> dict:
    """The environment of a graph's processes. ``discovery``: the
    ROS_AUTOMATIC_DISCOVERY_RANGE to use, or None to keep the environment's (and its
    ROS_STATIC_PEERS), localhost only if it sets neither."""
    env = dict(base if base is not None else os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    if discovery is not None:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery
    elif not env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") and not env.get("ROS_STATIC_PEERS"):
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    # One BLAS thread per node: the matrices are tiny, and idle OpenBLAS threads spinning
    # on two cores shared by five processes cost more than all the arithmetic.
    for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(k, "1")
    return use_dds_profile(env)


def _die_with_parent(parent: int | None = None) -> None:
    """In the child: get SIGTERM when the launching process dies, however it dies, so no
    node outlives its launcher (Linux prctl PR_SET_PDEATHSIG). The signal comes when the
    *thread* that forked the child ends: :class:`_Spawner` forks every node from one thread
    that lasts as long as the process. ``parent``: the launcher's pid; if it is already
    gone (it died before the prctl), the child exits at once."""
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        return
    if parent is not None and os.getppid() != parent:
        os._exit(1)


class _Spawner:
    """The one thread that forks node processes. PR_SET_PDEATHSIG ties a child to the
    thread that forked it, so a child forked by a short-lived thread (a worker that
    restarts its graph, a thread pool) would get its signal when that thread ends, and one
    forked by a thread that ends with the process lives on only if the tie is skipped.
    This thread is started once, is never joined, and ends only with the process: every
    node it forks dies with its launcher, whichever thread asked for it."""

    def __init__(self):
        self._lock = threading.Lock()
        self._jobs: list = []
        self._wake = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None

    def popen(self, *args, **kwargs) -> subprocess.Popen:
        if threading.current_thread() is self._thread:
            return subprocess.Popen(*args, **kwargs)
        done = threading.Event()
        box: dict = {}
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._serve, name="quad_spawner",
                                                daemon=True)
                self._thread.start()
            self._jobs.append((args, kwargs, box, done))
            self._wake.notify()
        done.wait()
        if "error" in box:
            raise box["error"]
        return box["proc"]

    def _serve(self) -> None:
        while True:
            with self._lock:
                while not self._jobs:
                    self._wake.wait()
                args, kwargs, box, done = self._jobs.pop(0)
            try:
                box["proc"] = subprocess.Popen(*args, **kwargs)
            except BaseException as e:     # noqa: BLE001 (handed to the caller)
                box["error"] = e
            done.set()


_SPAWNER = _Spawner()


def _fifo(priority: int) -> bool:
    """In the child: run under SCHED_FIFO at ``priority`` (1..99) if the system permits it
    (root, CAP_SYS_NICE or RLIMIT_RTPRIO >= priority). Every thread the node starts later
    (Fast DDS's, the executor's) inherits it. False where it is refused."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (OSError, AttributeError):
        return False


def scheduling_of(pid: int) -> dict:
    """How process ``pid`` is scheduled: {"policy": "SCHED_FIFO", "priority": N} or
    {"policy": "SCHED_OTHER", "nice": n}; {"policy": None} once it is gone."""
    try:
        policy = os.sched_getscheduler(pid)
        if policy in (os.SCHED_FIFO, os.SCHED_RR):
            return {"policy": "SCHED_FIFO" if policy == os.SCHED_FIFO else "SCHED_RR",
                    "priority": os.sched_getparam(pid).sched_priority}
        return {"policy": "SCHED_OTHER", "nice": os.getpriority(os.PRIO_PROCESS, pid)}
    except OSError:
        return {"policy": None}


def scheduling_report(procs, priority: int, nice: int) -> dict:
    """What real-time scheduling ``procs`` got (read back from the kernel, not assumed), for
    the summary: {"policy": "SCHED_FIFO", "priority": N}, or the fallback (nice, or as they
    were) with the reason; "nodes" when they differ."""
    got = {p.name: scheduling_of(p.proc.pid) for p in procs}
    kinds = {tuple(sorted(v.items())) for v in got.values()}
    out = dict(next(iter(got.values()))) if len(kinds) == 1 else {"policy": "mixed"}
    if out.get("policy") != "SCHED_FIFO" or out.get("priority") != priority:
        soft = _rlimit("RLIMIT_RTPRIO")
        out["reason"] = (f"SCHED_FIFO {priority} refused (needs root, CAP_SYS_NICE or "
                         f"RLIMIT_RTPRIO >= {priority}; RLIMIT_RTPRIO is {soft})")
        if out.get("policy") == "SCHED_OTHER" and out.get("nice") != nice:
            out["reason"] += f"; nice {nice} refused too (needs root or CAP_SYS_NICE)"
    if len(kinds) > 1:
        out["nodes"] = got
    return out


def _rlimit(name: str):
    try:
        import resource
        soft = resource.getrlimit(getattr(resource, name))[0]
        return "unlimited" if soft == resource.RLIM_INFINITY else soft
    except (ImportError, AttributeError, OSError, ValueError):
        return "unknown"


class Process:
    """One node process with its log file. It dies with the process that started it,
    however that one dies (SIGTERM through PR_SET_PDEATHSIG), from whichever thread it was
    started. ``realtime_priority`` > 0: SCHED_FIFO at that priority where the system
    permits it, else ``nice``, else as it is (:func:`scheduling_report` says which)."""

    def __init__(self, package: str, executable: str, ros_args: list, env: dict,
                 log_dir: Path | None = None, name: str | None = None, nice: int = 0,
                 realtime_priority: int = 0, argv: list | None = None):
        """``argv``: the executable's arguments, instead of ``--ros-args`` + ``ros_args``."""
        self.name = name or f"{package}/{executable}"
        cmd = [str(find_executable(package, executable)),
               *(argv if argv is not None else ["--ros-args", *ros_args])]
        self.cmd = cmd
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            self.log_path = log_dir / f"{self.name.replace('/', '_')}.log"
            out = open(self.log_path, "w")
        else:
            self.log_path, out = None, subprocess.DEVNULL
        parent = os.getpid()

        def preexec():
            _die_with_parent(parent)
            if realtime_priority and _fifo(realtime_priority):
                return               # nice does not apply under SCHED_FIFO
            if nice:
                try:
                    os.nice(nice)    # a real-time loop first (root or CAP_SYS_NICE only)
                except OSError:
                    pass
        try:
            self.proc = _SPAWNER.popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL, start_new_session=True,
                                       preexec_fn=preexec, pass_fds=domain_claim_fds(env))
        finally:
            if log_dir is not None:
                out.close()          # the child holds its own copy

    def alive(self) -> bool:
        return self.proc.poll() is None

    def rss_mb(self) -> float:
        return rss_mb(self.proc.pid)

    def cpu_s(self) -> float:
        return cpu_s(self.proc.pid)

    def interrupt(self) -> None:
        if self.alive():
            self.proc.send_signal(signal.SIGINT)

    def wait(self, timeout: float) -> int | None:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def dump_stacks(self) -> None:
        """Ask a hung node for its threads' Python stacks (node_tools.run registers
        faulthandler on SIGUSR1); they land in its log."""
        if self.alive():
            self.proc.send_signal(signal.SIGUSR1)
            self.wait(1.0)

    def kill(self) -> None:
        if self.alive():
            self.proc.kill()
            self.proc.wait(5)

    def node_codes(self, code: int | None) -> dict:
        """The exit code of each node it held, by name, given its own ``code``."""
        return {self.name: code}

    def exit_message(self) -> str:
        """What ended it, for a flight that ends because it did."""
        return f"{self.name} exited with {self.proc.returncode}"

    def log_tail(self, n: int = 20) -> str:
        if self.log_path is None or not self.log_path.exists():
            return ""
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])


class ContainerProcess(Process):
    """One ``quad_bringup container`` process holding the nodes of ``specs`` ((package,
    executable, ros_args) triples) in one executor. Supervised as one process (it lives
    and ends with all its nodes); each node's exit code comes from the container's status
    file (quad_bringup.container), by the name each node would have as a :class:`Process`
    of its own (``names``, default ``package/executable``)."""

    def __init__(self, specs, env: dict, log_dir: Path | None = None, names=None,
                 nice: int = 0, realtime_priority: int = 0, name: str = "quad_bringup/container"):
        import tempfile
        self.members = list(names or [f"{pkg}/{exe}" for pkg, exe, _ in specs])
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            self.status_path, self._temp = log_dir / f"{name.replace('/', '_')}.status.json", False
        else:
            fd, path = tempfile.mkstemp(prefix="quad_container_", suffix=".json")
            os.close(fd)
            os.unlink(path)
            self.status_path, self._temp = Path(path), True
        self._status: dict | None = None
        argv = ["--status", str(self.status_path)]
        for pkg, exe, args in specs:
            argv += ["--node", pkg, exe, "--ros-args", *args]
        super().__init__("quad_bringup", "container", [], env, log_dir, name, nice,
                         realtime_priority, argv=argv)

    def status(self) -> dict | None:
        """The container's report of its nodes' codes (None: not written; killed)."""
        if self._status is None and not self.alive():
            import json
            try:
                self._status = json.loads(self.status_path.read_text())
            except (OSError, ValueError):
                return None
            if self._temp:
                self.status_path.unlink(missing_ok=True)
        return self._status

    def node_codes(self, code: int | None) -> dict:
        st = self.status()
        if st is None or len(st.get("nodes", ())) != len(self.members):
            return {m: code for m in self.members}
        return {m: n["code"] for m, n in zip(self.members, st["nodes"])}

    def exit_message(self) -> str:
        code, st = self.proc.returncode, self.status()
        failed = st.get("failed") if st else None
        if failed:
            member = next((m for m, n in zip(self.members, st["nodes"])
                           if n["node"] == failed), failed)
            return f"{member} (node {failed} in {self.name}) exited with {code}"
        return f"{self.name} (holding {', '.join(self.members)}) exited with {code}"


def spawn_graph(specs, env: dict, log_dir: Path | None = None, compose: bool = False,
                names=None, nice: int = 0, realtime_priority: int = 0) -> list:
    """Start the nodes of ``specs`` ((package, executable, ros_args) triples): one
    :class:`Process` each (what ``ros2 run`` starts), or with ``compose`` one
    :class:`ContainerProcess` holding them all. ``names``: the processes' names (default
    ``package/executable``)."""
    names = list(names or [f"{pkg}/{exe}" for pkg, exe, _ in specs])
    if compose:
        return [ContainerProcess(specs, env, log_dir, names, nice, realtime_priority)]
    return [Process(pkg, exe, args, env, log_dir, name=n, nice=nice,
                    realtime_priority=realtime_priority)
            for (pkg, exe, args), n in zip(specs, names)]


def stop_all(procs, timeout: float = 10.0) -> dict:
    """SIGINT every process, wait, SIGKILL the ones that hang. Returns name -> exit code
    (None for one that had to be killed); a container's, each of its nodes'."""
    for p in procs:
        p.interrupt()
    codes = {}
    deadline = time.monotonic() + timeout
    for p in procs:
        code = p.wait(max(0.1, deadline - time.monotonic()))
        if code is None:
            p.dump_stacks()
            p.kill()
        codes.update(p.node_codes(code))
    return codes

"""``container``: several nodes of the graph in one process and one executor (composition).

    ros2 run quad_bringup container [--status FILE] \\
        --node quad_sim plant [--ros-args ARGS...] --node quad_trajectory reference ...

Each ``--node PACKAGE EXECUTABLE`` builds the node that ``ros2 run PACKAGE EXECUTABLE``
runs (the module's ``make_node``, found through the executable's console-script entry),
with its own ``--ros-args`` (parameters, params files, namespace, remappings: the node's
only, none is global), so the nodes are the same nodes on the same topics as in separate
processes: ``ros2 node list``, ``param set`` and ``topic echo`` see them as they see those.
All of them spin in one executor (quad_core.node_tools.make_executor: the EventsExecutor)
and Fast DDS writes in the publishing thread (quad_core.dds.publish_in_thread), so a
delivery between them is a call in this process, not a wake-up of another one.

The nodes live and end together, as fly supervises a graph: the container stops on SIGINT
or SIGTERM, when a node's work is done (``done``), or when a callback of a node raises (its
traceback goes to the log, named by the node). Then every node is torn down in this
process and the container exits with the first non-zero code among them (1 for the node
that raised), else 0. Its last line on stdout, and ``--status FILE`` (JSON, written
whole), give each node's code: ``{"nodes": [{"package", "executable", "node", "code"}],
"failed": <node or null>, "code": N}``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import sys
import traceback

PROG = "container"
STATUS_PREFIX = "container: exit codes "     # the last line on stdout


@dataclass
class Member:
    """One node of the container: what builds it and, once built, the node and its end."""
    package: str
    executable: str
    ros_args: list = field(default_factory=list)
    node: object = None
    code: int | None = None
    name: str = ""


def parse(argv: list):
    """(status file or None, [Member]); ValueError with a one-line reason."""
    args, status, members = list(argv), None, []
    while args:
        a = args.pop(0)
        if a == "--status" and args:
            status = args.pop(0)
        elif a == "--node":
            if len(args) < 2 or args[0].startswith("-") or args[1].startswith("-"):
                raise ValueError("--node wants PACKAGE EXECUTABLE")
            m = Member(args.pop(0), args.pop(0))
            if args and args[0] == "--ros-args":
                args.pop(0)
                while args and args[0] != "--node":
                    m.ros_args.append(args.pop(0))
                if m.ros_args and m.ros_args[-1] == "--":
                    m.ros_args.pop()
            members.append(m)
        elif a in ("-h", "--help"):
            print(__doc__)
            raise SystemExit(0)
        else:
            raise ValueError(f"unexpected {a!r} (each node is --node PACKAGE EXECUTABLE "
                             f"[--ros-args ...])")
    if not members:
        raise ValueError("no --node given")
    return status, members


def node_factory(package: str, executable: str):
    """``make_node`` of the node that ``ros2 run package executable`` runs; LookupError
    when there is no such executable or it is not a node of the stack."""
    import importlib
    from importlib import metadata
    dist = None
    for name in (package, package.replace("_", "-")):
        try:
            dist = metadata.distribution(name)
            break
        except metadata.PackageNotFoundError:
            continue
    eps = [ep for ep in (dist.entry_points if dist else ())
           if ep.group == "console_scripts" and ep.name == executable]
    if not eps:
        raise LookupError(f"no executable {executable!r} in package {package!r}")
    module = _node_module(eps[0])
    make = getattr(importlib.import_module(module), "make_node", None) if module else None
    if make is None:
        raise LookupError(f"{package} {executable} is not a node a container can hold")
    return make


def _node_module(ep) -> str | None:
    """The node module a console-script entry runs (quad_core.environment.node_entry keeps
    it). The entry's name can be shadowed in its package by a submodule of the same name
    once that is imported (quad_sim.plant, the ROS-free plant): then the package's
    ``__init__`` is read again, apart, for the entry itself."""
    import importlib.util
    import types
    target = ep.load()
    if isinstance(target, types.ModuleType):
        package, _, attr = ep.value.partition(":")
        spec = importlib.util.find_spec(package.strip())
        fresh = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(fresh)
        target = getattr(fresh, attr.strip(), None)
    return getattr(target, "module", None)


def _guard(member: Member, node, failures: list) -> None:
    """A callback of ``node`` that raises ends the container: its traceback is logged with
    the node's name and kept in ``failures``; the callback returns as if it had not run,
    so the executor goes on until the spin loop sees the failure (no other node hangs)."""
    for ent in [*node.subscriptions, *node.timers, *node.services]:
        cb = ent.callback

        def wrapped(*args, _cb=cb, _service=hasattr(ent, "srv_type")):
            try:
                return _cb(*args)
            except Exception:  # noqa: BLE001 (a bug of the node: the container ends)
                if not any(f is member for f, _ in failures):
                    text = traceback.format_exc()
                    failures.append((member, text))
                    print(f"[ERROR] {PROG}: node {member.name} ({member.package} "
                          f"{member.executable}) raised:\n{text}", file=sys.stderr,
                          flush=True)
                return args[-1] if _service else None
        ent.callback = wrapped


def build(members: list, failures: list, context) -> int:
    """Build every member's node (0), or stop at the first that cannot start: 2 for a user
    error (one line), 1 for a bug (its traceback)."""
    from quad_core.node_tools import build_node
    for m in members:
        what = f"{m.package} {m.executable}"
        try:
            make = node_factory(m.package, m.executable)
            m.node, m.code = build_node(make, what, context=context,
                                        cli_args=["--ros-args", *m.ros_args],
                                        use_global_arguments=False)
        except LookupError as e:
            print(f"[FATAL] {PROG}: {e}", file=sys.stderr)
            m.code = 2
        except Exception:  # noqa: BLE001 (a bug while building: its traceback, exit 1)
            print(f"[FATAL] {PROG}: {what} failed to start:\n{traceback.format_exc()}",
                  file=sys.stderr)
            m.code = 1
        if m.node is None:
            return m.code
        m.name = m.node.get_fully_qualified_name()
        _guard(m, m.node, failures)
    return 0


def compose(members: list, stopping: list) -> int:
    """Build, spin and tear down ``members`` in this process; returns the exit code."""
    import rclpy
    from quad_core.node_tools import (_teardown_watchdog, destroy_node, finish_node,
                                      make_executor, spin)
    failures: list = []
    code = build(members, failures, rclpy.get_default_context())
    built = [m for m in members if m.node is not None]
    executor = None
    try:
        if code == 0:
            executor = make_executor()
            for m in built:
                executor.add_node(m.node)
            spin(executor, stop=lambda: bool(stopping) or bool(failures)
                 or any(getattr(m.node, "done", False) for m in built))
        for m in built:
            m.code = 1 if any(f is m for f, _ in failures) else finish_node(m.node)
    except BaseException:  # noqa: BLE001 (a bug outside the nodes' callbacks)
        traceback.print_exc()
        code = 1
    code = code or next((m.code for m in members if m.code), 0)
    _teardown_watchdog(code)
    for m in built:
        if executor is not None:
            executor.remove_node(m.node)
    if executor is not None:
        executor.shutdown(timeout_sec=1.0)
    for m in built:
        destroy_node(m.node)
    return code


def report(members: list, code: int, status: str | None) -> None:
    """Each node's code: the last line on stdout and, with --status, a JSON file."""
    failed = next((m for m in members if m.code and m.node is not None), None)
    out = {"nodes": [{"package": m.package, "executable": m.executable, "node": m.name,
                      "code": m.code} for m in members],
           "failed": failed.name if failed is not None else None, "code": code}
    print(STATUS_PREFIX + json.dumps(out), flush=True)
    if status:
        tmp = Path(f"{status}.tmp{os.getpid()}")
        tmp.write_text(json.dumps(out))
        os.replace(tmp, status)


def main(argv=None) -> int:
    from quad_core.environment import exit_on_bad_environment
    exit_on_bad_environment(PROG)
    try:
        status, members = parse(sys.argv[1:] if argv is None else argv)
    except ValueError as e:
        print(f"{PROG}: {e} (see {PROG} --help)", file=sys.stderr)
        return 2
    from quad_core.dds import publish_in_thread
    from quad_core.node_tools import exit_process, start_process
    publish_in_thread(os.environ)                # before rclpy makes the participant
    stopping = start_process([sys.argv[0]])      # no global --ros-args: each node's own
    if stopping is None:
        return 2
    code = 1
    try:
        code = compose(members, stopping)
        report(members, code, status)
    finally:
        exit_process(code)     # the process-level exit, as a node's ros2 run entry
    return code


if __name__ == "__main__":
    raise SystemExit(main())

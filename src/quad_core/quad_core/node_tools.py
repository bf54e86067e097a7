"""A node's ``main``: init rclpy, spin the node in the stack's executor, tear it down
cleanly (``run``, ``make_executor``, ``spin``).
"""
from __future__ import annotations

import os
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.task import Future

from quad_core.process import exit_process


# -- main ------------------------------------------------------------------------------
def make_executor(context=None):
    """The executor every node spins in: rclpy's C++ EventsExecutor (several times less
    overhead per callback than the SingleThreadedExecutor, whose wait-set rebuild in Python
    costs ~0.4 ms per wake-up; ``./quad bench`` prices both). QUAD_EXECUTOR=single selects
    the classic one."""
    if os.environ.get("QUAD_EXECUTOR", "events") == "single":
        return SingleThreadedExecutor(context=context)
    from rclpy.experimental import EventsExecutor
    return EventsExecutor(context=context)


# s between two looks at whether to stop.
STOP_CHECK_PERIOD = 0.01


def spin_for(executor, timeout: float) -> None:
    """Run ``executor``'s callbacks for ``timeout`` s. The EventsExecutor runs every
    callback that comes in that time in one call (spin_until_future_complete on a future
    nothing completes), where its spin_once runs one and pays a GIL hand-over, a lock and
    a Context.ok() for each (docs/benchmarks.md prices both); the SingleThreadedExecutor
    one callback at most (spin_once)."""
    if isinstance(executor, SingleThreadedExecutor):
        executor.spin_once(timeout_sec=timeout)
    else:
        executor.spin_until_future_complete(Future(), timeout_sec=timeout)


def spin(executor, context=None, stop=None) -> None:
    """Spin until ``stop()`` is true or the context shuts down (looked at every
    STOP_CHECK_PERIOD s), the executor's callbacks in batches (:func:`spin_for`).

    Not the executor's spin(): in this rclpy build EventsExecutor.spin() neither fires
    timers nor returns on shutdown. On a thread of its own, use :class:`SpinThread`."""
    ok = (lambda: rclpy.ok(context=context)) if context is not None else rclpy.ok
    stop = stop or (lambda: False)
    try:
        while ok() and not stop():
            spin_for(executor, STOP_CHECK_PERIOD)
    except ExternalShutdownException:
        pass


class SpinThread:
    """An executor spun (:func:`spin`) on a daemon thread of its own, as a process that
    also does other work spins its node (the launcher, the tuner's episodes).

    :meth:`stop` ends the spinning first and shuts the context down after: a launcher
    whose main thread shut rclpy down while its spin thread was inside the executor hung
    in rclpy.shutdown."""

    def __init__(self, executor, context, name: str = "spin"):
        import threading
        self.context = context
        self._stop: list = []
        self.thread = threading.Thread(target=spin, args=(executor, context),
                                       kwargs={"stop": lambda: bool(self._stop)},
                                       name=name, daemon=True)
        self.thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop spinning (within STOP_CHECK_PERIOD s, or ``timeout`` s for a callback that
        runs on), then shut the context down."""
        self._stop.append(True)
        self.thread.join(timeout=timeout)
        rclpy.shutdown(context=self.context)
        self.thread.join(timeout=timeout)


def run(node_factory, args=None) -> int:
    """The ``ros2 run`` entry of one node: init rclpy, build the node, spin until SIGINT /
    SIGTERM (or the node is ``done``), tear it down and end the process with its code.

    The signals only set a flag; the spin loop sees it within 0.1 s and the node is torn
    down outside the executor (shutting the context down under a running EventsExecutor
    crashes it), in order: executor, node, context. A node that cannot start (an
    environment rclpy cannot start in, bad parameters) says why in one line and returns 2.

    The node's work is done when the spin loop ends, so the teardown runs under a watchdog:
    if the middleware has not let go within TEARDOWN_TIMEOUT s, the threads' stacks go to
    the log with a warning and the process exits with the node's code (a Ctrl-C always
    ends the node; the log says where it stuck). Only this entry (and the container's,
    quad_bringup.container) ends the process: a node itself is built with
    :func:`build_node` and torn down with :func:`destroy_node`, so several can share one.
    """
    stopping = start_process(args)
    if stopping is None:
        return 2
    node = executor = None
    code = 0
    try:
        node, code = build_node(node_factory)
        if node is None:
            return code              # also the watchdog's, should the teardown hang
        executor = make_executor()
        executor.add_node(node)
        spin(executor, stop=lambda: bool(stopping) or getattr(node, "done", False))
        code = finish_node(node)
    except BaseException:
        # The process ends with os._exit below, which would swallow the exception: a bug's
        # traceback goes to the log here, and the exit code says it failed.
        import traceback
        traceback.print_exc()
        code = 1
    finally:
        _teardown_watchdog(code)
        if executor is not None:
            executor.remove_node(node)
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            _release(node)
        exit_process(code)
    return code


def start_process(args=None):
    """What a process that hosts nodes sets up once, before rclpy: the environment check,
    SIGUSR1 -> every thread's Python stack in the log (stop_all asks for it before it
    SIGKILLs a node that did not exit on SIGINT, so a hang says where it hung), SIGINT /
    SIGTERM -> a flag, the DDS profile, ``rclpy.init(args)``. Returns the flag (a list, not
    empty once a signal came), or None after one line on stderr when rcl refuses."""
    from quad_core.environment import exit_on_bad_environment
    exit_on_bad_environment()    # the nodes' entries check before rclpy loads; this is for
                                 # the ones that start here otherwise (python -m, the tuner)
    import faulthandler
    import signal
    from rclpy.signals import SignalHandlerOptions
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stopping: list = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    from quad_core.dds import use_dds_profile
    use_dds_profile(os.environ)     # e.g. under `ros2 run`; before rclpy makes a participant
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as e:       # noqa: BLE001 (rcl's errors: bad --ros-args, security, ...)
        print(f"[FATAL] cannot start: {_first_line(e)}", file=sys.stderr)
        return None
    return stopping


def build_node(node_factory, what: str = "", **node_kwargs):
    """``node_factory(**node_kwargs)`` -> (node, 0); (None, 2) after one line on stderr
    when a user can fix why it did not start (bad parameters, an rcl refusal such as
    SROS2 Enforce). A bug raises: its traceback belongs in the log. ``what``: the node's
    name in that line (several nodes in one process)."""
    try:
        return node_factory(**node_kwargs), 0
    except Exception as e:   # noqa: BLE001 (bad parameters; rcl: e.g. SROS2 Enforce)
        if not _user_error(e):
            raise
        print(f"[FATAL] cannot start{' ' + what if what else ''}: {_first_line(e)}",
              file=sys.stderr)
        return None, 2


def finish_node(node) -> int:
    """The end of a node's work, the executor stopped: its own threads' work ends first
    (``on_shutdown``, e.g. the tuner's GA); returns its exit code (``exit_code``, 0)."""
    if hasattr(node, "on_shutdown"):
        node.on_shutdown()
    return getattr(node, "exit_code", 0)


def destroy_node(node) -> None:
    """Tear ``node`` down without ending the process: its endpoints, then its helper nodes
    and itself (the node removed from its executor first)."""
    _release(node)
    for n in getattr(node, "helper_nodes", lambda: [])():
        n.destroy_node()
    node.destroy_node()


def _user_error(e: Exception) -> bool:
    """What a user can cause when starting a node: a bad value or type (our validation,
    rclpy's parameter range and type checks), a bad name, an rcl refusal (e.g. SROS2)."""
    from rclpy.exceptions import NameValidationException, ParameterException
    return isinstance(e, (ValueError, TypeError, ParameterException, NameValidationException)) \
        or type(e).__name__ == "RCLError"


def _release(node) -> None:
    """Destroy every publisher, subscription, client, service and timer of ``node`` and
    of its helper nodes (``helper_nodes``), as rclpy's destroy_node does first."""
    for n in [node, *getattr(node, "helper_nodes", lambda: [])()]:
        for p in list(n.publishers):
            n.destroy_publisher(p)
        for sub in list(n.subscriptions):
            n.destroy_subscription(sub)
        for c in list(n.clients):
            n.destroy_client(c)
        for srv in list(n.services):
            n.destroy_service(srv)
        for t in list(n.timers):
            n.destroy_timer(t)


def _first_line(e: Exception) -> str:
    text = str(e).strip() or type(e).__name__
    return text.splitlines()[0]


TEARDOWN_TIMEOUT = 5.0


def _teardown_watchdog(code: int, timeout: float = TEARDOWN_TIMEOUT) -> None:
    """Exit with ``code`` if the process is still alive ``timeout`` s from now.

    A daemon thread, so a normal exit is never delayed. Python stops daemon threads when
    the interpreter finalizes; a hang there (the middleware's destructors) is caught by
    faulthandler's C thread instead, a little later, which dumps the stacks and exits 1."""
    import faulthandler
    import threading

    def fire():
        time.sleep(timeout)
        print(f"[WARN] teardown did not finish in {timeout:g} s; the threads' stacks "
              f"follow; exiting with {code}", file=sys.stderr, flush=True)
        faulthandler.dump_traceback(all_threads=True)
        os._exit(code)
    threading.Thread(target=fire, name="teardown-watchdog", daemon=True).start()
    faulthandler.dump_traceback_later(timeout + 2.0, exit=True)

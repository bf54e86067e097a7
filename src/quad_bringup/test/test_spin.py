"""quad_core.node_tools.spin on a real rclpy node (its own domain, no other traffic): in
both executors, on the main thread and on a thread of its own, it runs the timers and the
deliveries a batch brings, returns once told to stop, and lets a callback's exception out
to the node's entry (which logs it and fails); a SpinThread stops before its context is
shut down."""
from __future__ import annotations

import threading
import time

import pytest
import rclpy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Int32

from quad_core import node_tools
from quad_core.qos import QOS_LOCKSTEP


@pytest.fixture(params=["events", "single"])
def node(request, monkeypatch):
    from quad_bringup.graph import pick_domain_id, release_domain_id
    monkeypatch.setenv("QUAD_EXECUTOR", request.param)
    domain = pick_domain_id()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    n = rclpy.create_node("spun", context=ctx, enable_rosout=False)
    ex = node_tools.make_executor(ctx)
    ex.add_node(n)
    yield n, ex, ctx
    ex.remove_node(n)
    ex.shutdown(timeout_sec=1.0)
    n.destroy_node()
    ctx.try_shutdown()
    release_domain_id(domain)


def spun_on(where, target):
    """Run ``target()`` on the main thread or on a thread of its own; its exception out."""
    if where == "main":
        return target()
    raised = []

    def body():
        try:
            target()
        except BaseException as e:      # noqa: BLE001 (handed back to the test)
            raised.append(e)
    t = threading.Thread(target=body)
    t.start()
    t.join(timeout=90.0)
    assert not t.is_alive(), "spin did not return"
    if raised:
        raise raised[0]


@pytest.mark.parametrize("where", ["main", "thread"])
def test_spin_runs_timers_and_deliveries_until_told_to_stop(node, where):
    n, ex, ctx = node
    got, ticks = [], []
    pub = n.create_publisher(Int32, "echo", QOS_LOCKSTEP)
    n.create_subscription(Int32, "echo", lambda m: got.append(m.data), QOS_LOCKSTEP)

    def tick():                 # every tick publishes; the deliveries come back to us
        ticks.append(time.monotonic())
        pub.publish(Int32(data=len(ticks)))
    n.create_timer(0.002, tick)
    t0 = time.monotonic()
    looks = []                  # what each look at stop() said

    def stop():
        looks.append(len(got) >= 50)
        return looks[-1] or time.monotonic() - t0 > 60.0     # the deadline: a hang fails
    spun_on(where, lambda: node_tools.spin(ex, ctx, stop=stop))
    assert len(got) >= 50, (len(got), len(ticks))
    assert got[:50] == list(range(1, 51))         # every delivery, in order
    assert looks[-1] and looks.count(True) == 1   # it ended at the first look that said so


@pytest.mark.parametrize("where", ["main", "thread"])
def test_a_callback_that_raises_ends_the_spin_with_its_exception(node, where):
    n, ex, ctx = node

    def boom():
        raise RuntimeError("a bug in a callback")
    n.create_timer(0.001, boom)
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="a bug in a callback"):
        spun_on(where, lambda: node_tools.spin(
            ex, ctx, stop=lambda: time.monotonic() - t0 > 20.0))


def test_a_spin_thread_stops_before_its_context_is_shut_down(node):
    n, ex, ctx = node
    ticks = []
    n.create_timer(0.001, lambda: ticks.append(ctx.ok()))
    spinning = node_tools.SpinThread(ex, ctx)
    t0 = time.monotonic()
    while len(ticks) < 20 and time.monotonic() - t0 < 30.0:
        time.sleep(0.01)
    assert len(ticks) >= 20
    spinning.stop()
    assert not spinning.thread.is_alive() and not ctx.ok()
    assert all(ticks)             # no callback ran once the context was shut down

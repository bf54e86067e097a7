"""quad_core.node_tools.spin on a real rclpy node (its own domain, no other traffic): in
both executors it runs the timers and the deliveries a batch brings, returns once told to
stop, and lets a callback's exception out to the node's entry (which logs it and fails)."""
from __future__ import annotations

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
    rclpy.shutdown(context=ctx)
    release_domain_id(domain)


def test_spin_runs_timers_and_deliveries_until_told_to_stop(node):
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
    node_tools.spin(ex, ctx, stop=stop)
    assert len(got) >= 50, (len(got), len(ticks))
    assert got[:50] == list(range(1, 51))         # every delivery, in order
    assert looks[-1] and looks.count(True) == 1   # it ended at the first look that said so


def test_a_callback_that_raises_ends_the_spin_with_its_exception(node):
    n, ex, ctx = node

    def boom():
        raise RuntimeError("a bug in a callback")
    n.create_timer(0.001, boom)
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="a bug in a callback"):
        node_tools.spin(ex, ctx, stop=lambda: time.monotonic() - t0 > 20.0)

"""quad_core.step_clock on real rclpy nodes (no traffic; here because the nodes take a
domain of their own from quad_bringup.graph): under use_sim_time the node keeps simulated
time without rclpy's /clock subscription, also after use_sim_time is set again;
QUAD_CLOCK=topic leaves rclpy's TimeSource as it is."""
from __future__ import annotations

import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from quad_core import step_clock
from quad_core.step_clock import StepClock


@pytest.fixture
def make_node():
    from quad_bringup.graph import pick_domain_id, release_domain_id
    domain = pick_domain_id()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    nodes = []

    def make(name, use_sim_time=True, namespace=None, cli_args=None):
        n = rclpy.create_node(name, context=ctx, namespace=namespace, cli_args=cli_args,
                              enable_rosout=False, parameter_overrides=[
                                  Parameter("use_sim_time", value=use_sim_time)])
        nodes.append(n)
        return n
    yield make
    for n in nodes:
        n.destroy_node()
    rclpy.shutdown(context=ctx)
    release_domain_id(domain)


def clock_topics(node) -> list:
    return [s.topic_name for s in node.subscriptions]


def test_sim_time_without_a_clock_subscription(make_node, monkeypatch):
    monkeypatch.delenv("QUAD_CLOCK", raising=False)
    node = make_node("stepped")
    assert clock_topics(node) == ["/clock"]         # rclpy's TimeSource
    clock = StepClock(node)
    assert clock_topics(node) == []
    assert node.get_parameter("use_sim_time").value is True
    assert node.get_clock().now().nanoseconds == 0  # no step yet, as before a /clock
    clock.reached(2_500_000_000)
    assert node.get_clock().now().nanoseconds == 2_500_000_000
    clock.reached(1_000_000_000)                    # a re-sent or replayed step
    assert node.get_clock().now().nanoseconds == 2_500_000_000


def test_setting_use_sim_time_again_does_not_bring_the_subscription_back(make_node,
                                                                          monkeypatch):
    monkeypatch.delenv("QUAD_CLOCK", raising=False)
    node = make_node("toggled")
    clock = StepClock(node)
    clock.reached(3_000_000_000)
    node.set_parameters([Parameter("use_sim_time", value=False)])
    assert node.get_clock().now().nanoseconds > 1_000_000_000_000_000_000   # system time
    node.set_parameters([Parameter("use_sim_time", value=True)])
    assert clock_topics(node) == []
    assert node.get_clock().now().nanoseconds == 3_000_000_000
    clock.reached(3_010_000_000)
    assert node.get_clock().now().nanoseconds == 3_010_000_000


def test_a_node_started_on_wall_time_gets_no_subscription_when_switched(make_node,
                                                                        monkeypatch):
    monkeypatch.delenv("QUAD_CLOCK", raising=False)
    node = make_node("wall", use_sim_time=False)
    clock = StepClock(node)
    clock.reached(4_000_000_000)
    assert node.get_clock().now().nanoseconds > 1_000_000_000_000_000_000
    node.set_parameters([Parameter("use_sim_time", value=True)])
    assert clock_topics(node) == []
    assert node.get_clock().now().nanoseconds == 4_000_000_000


def test_a_remapped_clock_topic_is_the_one_removed(make_node, monkeypatch):
    monkeypatch.delenv("QUAD_CLOCK", raising=False)
    node = make_node("ns", namespace="/quad1",
                     cli_args=["--ros-args", "-r", "/clock:=clock"])
    assert clock_topics(node) == ["/quad1/clock"]
    StepClock(node)
    assert clock_topics(node) == []


def test_quad_clock_topic_keeps_rclpys_time_source(make_node, monkeypatch):
    monkeypatch.setenv("QUAD_CLOCK", "topic")
    node = make_node("topic")
    clock = StepClock(node)
    assert clock_topics(node) == ["/clock"]
    clock.reached(5_000_000_000)                    # /clock alone moves it
    assert node.get_clock().now().nanoseconds == 0


def test_quad_clock_takes_steps_or_topic_only(monkeypatch):
    monkeypatch.setenv("QUAD_CLOCK", "wall")
    with pytest.raises(ValueError, match="QUAD_CLOCK='wall'"):
        step_clock.mode()

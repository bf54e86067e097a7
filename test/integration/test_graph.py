"""The real nodes as processes over Fast DDS: messages, lockstep, services, parameters."""
from __future__ import annotations

import math
import signal

import numpy as np

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from harness import double_param, wait_for
from quad_core import messages as M
from quad_core.qos import QOS_LATCHED_READER


# An observer that must see every message: as deep as the recorder's (the graph does not wait
# for it, so on a loaded machine it may lag far behind).
QOS_OBSERVE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                         reliability=ReliabilityPolicy.RELIABLE)


def collect(graph, msg_type, topic, qos=QOS_OBSERVE):
    """A list that fills with the topic's messages; ``.sub`` is the subscription."""
    box = Box()
    box.sub = graph.node.create_subscription(msg_type, topic, box.append, qos)
    return box


class Box(list):
    sub = None


def status_of(box):
    return {kv.key: kv.value for kv in box[-1].values} if box else {}


def call(graph, srv_type, name, request):
    return graph.call(srv_type, name, request)


def test_lockstep_messages_frames_and_clean_shutdown(graph):
    status = collect(graph, DiagnosticStatus, "status", QOS_LATCHED_READER)
    states = collect(graph, Odometry, "state")
    refs = collect(graph, MultiDOFJointTrajectory, "reference")
    clock = collect(graph, Clock, "/clock")
    graph.start_stack(plant={"duration": 2.0, "autostart": "false"})
    graph.begin([states.sub, refs.sub, clock.sub])
    wait_for(lambda: status_of(status).get("outcome") == "finished", 60, "episode end")
    wait_for(lambda: len(states) >= 201, 10, "201 states (0..2 s at 100 Hz)")
    steps_ns = [k * 10_000_000 for k in range(201)]
    graph.fill(refs, MultiDOFJointTrajectory, "reference",
               lambda r: M.stamp_ns(r.header.stamp), steps_ns)
    graph.fill(clock, Clock, "/clock", lambda c: M.stamp_ns(c.clock), steps_ns)
    codes = graph.stop()
    assert all(c == 0 for c in codes.values()), codes

    s = states[0]
    assert s.header.frame_id == "world" and s.child_frame_id == "base_link"
    stamps = [M.stamp_ns(m.header.stamp) for m in states]
    # Non-decreasing: an unanswered tick may be sent again (same stamp, same content).
    assert stamps == sorted(stamps)
    stamps = sorted(set(stamps))
    assert len(stamps) == 201
    steps = {b - a for a, b in zip(stamps, stamps[1:])}
    assert steps == {10_000_000}, steps      # exactly one control period per step
    for m in states:
        q = m.pose.pose.orientation
        assert abs(math.sqrt(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2) - 1.0) < 1e-9
    p0 = states[0].pose.pose.position
    assert (p0.x, p0.y, p0.z) == (0.0, 0.0, -1.0)           # the study's start
    # Every reference is stamped on a tick of the plant's clock.
    clock_ns = {M.stamp_ns(c.clock) for c in clock}
    ref_ns = {M.stamp_ns(r.header.stamp) for r in refs}
    assert set(stamps) <= ref_ns <= clock_ns
    r0 = min(refs, key=lambda r: M.stamp_ns(r.header.stamp)).points[0].transforms[0].translation
    assert (round(r0.x, 9), round(r0.y, 9), round(r0.z, 9)) == (2.0, 0.0, 2.0)
    st = status_of(status)
    assert int(st["steps"]) == 200 and int(st["refused_inputs"]) == 0


def test_gains_via_parameter_services(graph):
    graph.start("quad_backstepping", "controller", config="paper")
    bad = call(graph, SetParameters, "/backstepping/set_parameters",
               SetParameters.Request(parameters=[double_param("k1", -1.0)]))
    assert not bad.results[0].successful
    assert "k1" in bad.results[0].reason
    nan = call(graph, SetParameters, "/backstepping/set_parameters",
               SetParameters.Request(parameters=[double_param("k2", float("nan"))]))
    assert not nan.results[0].successful and "k2" in nan.results[0].reason
    wrong_type = Parameter(name="k3", value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value="fast"))
    typed = call(graph, SetParameters, "/backstepping/set_parameters",
                 SetParameters.Request(parameters=[wrong_type]))
    assert not typed.results[0].successful and typed.results[0].reason
    # All or nothing: one bad value in a set rejects the whole set.
    atomic = call(graph, SetParametersAtomically, "/backstepping/set_parameters_atomically",
                  SetParametersAtomically.Request(parameters=[double_param("k1", 20.0),
                                                              double_param("k4", 0.0)]))
    assert not atomic.result.successful
    got = call(graph, GetParameters, "/backstepping/get_parameters",
               GetParameters.Request(names=["k1", "k4"]))
    assert [v.double_value for v in got.values] == [13.24, 13.30]   # paper.yaml, unchanged
    ok = call(graph, SetParameters, "/backstepping/set_parameters",
              SetParameters.Request(parameters=[double_param("k1", 20.0)]))
    assert ok.results[0].successful
    got = call(graph, GetParameters, "/backstepping/get_parameters",
               GetParameters.Request(names=["k1"]))
    assert got.values[0].double_value == 20.0
    codes = graph.stop()
    assert all(c == 0 for c in codes.values()), codes


def test_reset_starts_a_new_episode_on_a_monotonic_clock(graph):
    status = collect(graph, DiagnosticStatus, "status", QOS_LATCHED_READER)
    states = collect(graph, Odometry, "state")
    clock = collect(graph, Clock, "/clock")
    graph.start_stack(plant={"duration": 0.5, "autostart": "false"})
    graph.begin([states.sub, clock.sub])
    wait_for(lambda: status_of(status).get("outcome") == "finished", 60, "episode 1 end")
    wait_for(lambda: len({M.stamp_ns(m.header.stamp) for m in states}) == 51, 10,
             "the 51 states of episode 1")
    n1 = len(states)
    # What cannot change on a running plant is read-only, and a set says so.
    mode = Parameter(name="mode", value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                       string_value="realtime"))
    ro = call(graph, SetParameters, "/plant/set_parameters",
              SetParameters.Request(parameters=[mode, double_param("control_period", 0.02)]))
    assert [r.successful for r in ro.results] == [False, False]
    assert all("read-only" in r.reason for r in ro.results), [r.reason for r in ro.results]
    res = call(graph, Trigger, "/mpc/reset", Trigger.Request())
    assert res.success
    res = call(graph, Trigger, "/plant/reset", Trigger.Request())
    assert res.success and "episode 2" in res.message
    wait_for(lambda: status_of(status).get("episode") == "2"
             and status_of(status).get("outcome") == "finished", 60, "episode 2 end")
    last1 = max(M.stamp_ns(m.header.stamp) for m in states[:n1])
    wait_for(lambda: len({M.stamp_ns(m.header.stamp) for m in states
                          if M.stamp_ns(m.header.stamp) > last1}) >= 51, 10,
             "the 51 states of episode 2")
    ticks = [M.stamp_ns(c.clock) for c in clock]
    assert all(b >= a for a, b in zip(ticks, ticks[1:])), "clock went back"
    second = next(m for m in states if M.stamp_ns(m.header.stamp) > last1)
    p = second.pose.pose.position
    assert (p.x, p.y, p.z) == (0.0, 0.0, -1.0)              # back at the initial state
    assert M.stamp_ns(second.header.stamp) == last1 + 10_000_000
    codes = graph.stop()
    assert codes and all(c == 0 for c in codes.values()), codes


def test_a_dead_controller_ends_the_episode_with_a_clear_status(graph):
    status = collect(graph, DiagnosticStatus, "status", QOS_LATCHED_READER)
    states = collect(graph, Odometry, "state")
    nodes = graph.start_stack(plant={"duration": 100.0, "command_timeout": 1.0})
    wait_for(lambda: len(states) > 100, 60, "flight under way")
    nodes["mpc"].proc.send_signal(signal.SIGKILL)
    st = wait_for(lambda: status_of(status).get("outcome") == "command_timeout"
                  and status_of(status), 15, "command_timeout status")
    assert "torque" in status[-1].message
    assert float(st["sim_time"]) < 100.0
    assert nodes["plant"].alive()                          # the plant itself is fine
    codes = graph.stop()
    assert codes[nodes["plant"].name] == 0


def test_a_reset_mid_flight_starts_clean_after_the_announced_tick(graph):
    """episode_time for t_(k+1) goes out with the state of t_k. A reset in mid-flight
    starts the next episode after that tick, so no controller pairs the new episode's
    state with the old episode's reference: the second flight is the in-process one."""
    from quad_backstepping.backstepping import BacksteppingController
    from quad_sim.inprocess import fly
    from quad_mpc.mpc import LpvMpc
    from quad_sim.plant import Plant
    from quad_sim.vehicle import PAPER
    from quad_trajectory.trajectories import Helix
    from stack_config import tuned_gains, tuned_mpc
    states = collect(graph, Odometry, "state")
    refs = collect(graph, MultiDOFJointTrajectory, "reference")
    graph.start_stack(plant={"duration": 60.0, "autostart": "false"})
    graph.begin([states.sub, refs.sub])
    wait_for(lambda: len(states) > 150, 60, "episode 1 under way")
    res = call(graph, Trigger, "/plant/reset", Trigger.Request())     # mid-flight
    assert res.success and "episode 2" in res.message
    start2 = round(float(res.message.split("t=")[1].split()[0]) * 1e9)
    wait_for(lambda: sum(M.stamp_ns(m.header.stamp) >= start2 for m in states) > 100, 60,
             "episode 2 under way")
    codes = graph.stop()
    assert len(codes) == 4 and set(codes.values()) == {0}, codes
    last1 = max(M.stamp_ns(m.header.stamp) for m in states if M.stamp_ns(m.header.stamp)
                < start2)
    # The old episode announced last1 + 1 period; episode 2 starts one period after that.
    assert start2 == last1 + 2 * 10_000_000
    assert last1 + 10_000_000 in {M.stamp_ns(r.header.stamp) for r in refs}
    second = {M.stamp_ns(m.header.stamp) - start2: m.pose.pose.position for m in states
              if M.stamp_ns(m.header.stamp) >= start2}
    solo = fly(Plant(PAPER), Helix(), BacksteppingController(PAPER.mass, PAPER.gravity,
                                                             tuned_gains()),
               LpvMpc(tuned_mpc()), 1.0, 0.01)
    got = np.array([(second[k * 10_000_000].x, second[k * 10_000_000].y,
                     second[k * 10_000_000].z) for k in range(101)])
    np.testing.assert_allclose(got, np.asarray(solo.pos), rtol=0, atol=1e-9)


def test_a_teardown_that_hangs_still_ends_the_node_with_its_code():
    # The watchdog run() arms when its spin loop ends: a middleware that never lets go
    # must not keep a Ctrl-C'd node alive. It exits with the node's code and says why.
    import subprocess
    import sys
    code = ("import time\n"
            "from quad_core.node_tools import _teardown_watchdog\n"
            "_teardown_watchdog(3, timeout=0.3)\n"
            "time.sleep(60)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 3, r.stderr
    assert "teardown did not finish in 0.3 s" in r.stderr
    assert "time.sleep(60)" in r.stderr or "line 4" in r.stderr   # the stacks say where


def test_with_use_sim_time_a_node_stamps_its_diagnostics_on_the_plants_clock(graph):
    """The graph's nodes run with use_sim_time:=true (graph.node_spec): a controller's
    /diagnostics carry the plant's simulated time (seconds into the flight), not the wall
    clock's ~1.8e9 s. Here a refusal makes the position loop report: a second publisher
    on its ``reference`` input. Their clocks follow the steps they take
    (quad_core.step_clock): none of them subscribes to /clock."""
    from diagnostic_msgs.msg import DiagnosticArray
    from quad_core.qos import QOS_LOCKSTEP_PUB
    from quad_core.types import Reference
    diags, clocks = [], []
    graph.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    graph.node.create_subscription(Clock, "/clock", lambda m: clocks.append(
        M.stamp_ns(m.clock)), QOS_OBSERVE)
    graph.start_stack(plant={"duration": 600.0})
    wait_for(lambda: clocks and clocks[-1] > 2_000_000_000, 60, "2 s of simulated flight")
    assert [i.node_name for i in graph.node.get_subscriptions_info_by_topic("/clock")] \
        == ["probe"]                                   # this test's own
    got = call(graph, GetParameters, "/backstepping/get_parameters",
               GetParameters.Request(names=["use_sim_time"]))
    assert [v.bool_value for v in got.values] == [True]
    foreign = graph.node.create_publisher(MultiDOFJointTrajectory, "reference",
                                          QOS_LOCKSTEP_PUB)
    try:
        wait_for(lambda: foreign.get_subscription_count() >= 2, 30, "the foreign publisher "
                 "matched by the controller and the plant")
        ref = M.reference_to_msg(Reference(0.0, (0.0, 0.0, 2.0), (0, 0, 0), (0, 0, 0), 0.0),
                                 stamp=M.ns_to_stamp(clocks[-1]))

        def reported():
            foreign.publish(ref)
            return [s for d in diags for s in d.status if s.name == "/backstepping"
                    and any(kv.key.startswith("refused") for kv in s.values)]
        wait_for(reported, 30, "the position loop to report the refused reference")
    finally:
        graph.node.destroy_publisher(foreign)
    stamps = [M.stamp_ns(d.header.stamp) for d in diags
              if any(s.name == "/backstepping" for s in d.status)]
    assert stamps and all(0 < ns <= clocks[-1] for ns in stamps), (stamps, clocks[-1])
    assert set(graph.stop().values()) == {0}

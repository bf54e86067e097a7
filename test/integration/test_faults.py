"""Bad input over the graph: refused, counted, never passed on, and the node keeps running."""
from __future__ import annotations

import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from harness import wait_for
from quad_core import messages as M
from quad_core.qos import QOS_LOCKSTEP, QOS_PUB
from quad_core.types import Reference, VehicleState


def refused_counts(diags, node_name):
    out = {}
    for arr in diags:
        for st in arr.status:
            if st.name == node_name:
                out = {kv.key: int(kv.value) for kv in st.values if kv.key.startswith("refused")}
    return out


def test_controllers_refuse_malformed_inputs_and_keep_running(graph):
    bs = graph.start("quad_backstepping", "controller")
    mpc = graph.start("quad_mpc", "controller")
    n = graph.node
    pub_state = n.create_publisher(Odometry, "state", QOS_PUB)
    pub_ref = n.create_publisher(MultiDOFJointTrajectory, "reference", QOS_PUB)
    pub_rot = n.create_publisher(JointState, "rotor_speeds", QOS_PUB)
    thrust, torque, diags = [], [], []
    n.create_subscription(WrenchStamped, "thrust", thrust.append, QOS_LOCKSTEP)
    n.create_subscription(WrenchStamped, "torque", torque.append, QOS_LOCKSTEP)
    n.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    wait_for(lambda: pub_state.get_subscription_count() >= 2
             and pub_ref.get_subscription_count() >= 1
             and pub_rot.get_subscription_count() >= 1, 30, "controllers subscribed")

    def good(t):
        st = VehicleState(t, (0.0, 0.0, 1.0))
        pub_state.publish(M.state_to_msg(st))
        pub_ref.publish(M.reference_to_msg(Reference(t, (0.0, 0.0, 1.2))))
        pub_rot.publish(M.rotors_to_msg(t, (342.0,) * 4))

    def answered(t_ns, last=[0.0]):
        # Like the plant: send the step again until it is answered (the controllers'
        # own connection to each other may still be forming).
        if any(M.stamp_ns(m.header.stamp) == t_ns for m in torque):
            return True
        if time.monotonic() - last[0] > 0.5:
            last[0] = time.monotonic()
            good(t_ns * 1e-9)
        return False

    wait_for(lambda: answered(0), 30, "an answer to a good step")
    nan_state = M.state_to_msg(VehicleState(0.01, (math.nan, 0.0, 1.0)))
    huge_ref = M.reference_to_msg(Reference(0.01, (0.0, 0.0, 1e9)))
    # (attitude_setpoint has its publisher, the backstepping node: a second one would be
    # refused as foreign, see test_intruders; its bad values are refused in test_wire.)
    for _ in range(3):
        pub_state.publish(nan_state)
        pub_ref.publish(huge_ref)
    wait_for(lambda: refused_counts(diags, "/backstepping")
             and refused_counts(diags, "/mpc"), 20, "refusals reported on /diagnostics")
    wait_for(lambda: answered(20_000_000), 30, "an answer after the bad input")
    # Stale and out-of-order stamps: a well-formed step older than the one just answered.
    for _ in range(2):
        good(0.015)
    stale = "stale or out-of-order stamp"
    wait_for(lambda: any(stale in k for k in refused_counts(diags, "/backstepping"))
             and any(stale in k for k in refused_counts(diags, "/mpc")), 20,
             "stale stamps refused and reported by both controllers")
    wait_for(lambda: answered(30_000_000), 30, "an answer after the stale input")
    assert all(math.isfinite(m.wrench.force.z) for m in thrust)
    assert all(math.isfinite(v) for m in torque for v in
               (m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z))
    assert not any(M.stamp_ns(m.header.stamp) in (10_000_000, 15_000_000)
                   for m in thrust + torque)
    assert bs.alive() and mpc.alive()
    codes = graph.stop()
    assert set(codes.values()) == {0}, codes


def test_plant_refuses_non_finite_commands_and_holds_the_last_good_one(graph):
    from diagnostic_msgs.msg import DiagnosticStatus
    from quad_core.qos import QOS_LATCHED_READER
    status = []
    graph.node.create_subscription(DiagnosticStatus, "status", status.append, QOS_LATCHED_READER)
    states = []
    graph.node.create_subscription(Odometry, "state", states.append, QOS_LOCKSTEP)
    plant = graph.start("quad_sim", "plant", {"duration": 0.05, "min_subscribers": 1,
                                              "initial_position":
                                              "[0.0, 0.0, 5.0]"})
    graph.start("quad_trajectory", "reference")
    pub_t = graph.node.create_publisher(WrenchStamped, "thrust", QOS_PUB)
    pub_q = graph.node.create_publisher(WrenchStamped, "torque", QOS_PUB)
    answered = set()

    def answer():
        for m in list(states):
            ns = M.stamp_ns(m.header.stamp)
            if ns in answered:
                continue
            answered.add(ns)
            u1 = math.nan if ns == 20_000_000 else 1.8 * 9.81
            t = M.wrench_to_msg(ns * 1e-9, force=(0.0, 0.0, u1))
            q = M.wrench_to_msg(ns * 1e-9, torque=(math.inf, 0.0, 0.0) if ns == 30_000_000
                                else (0.0, 0.0, 0.0))
            t.header.stamp = q.header.stamp = M.ns_to_stamp(ns)
            pub_t.publish(t)
            pub_q.publish(q)
            if ns == 20_000_000:        # stale: older than the step, and not a step at all
                late = M.wrench_to_msg(0.0, force=(0.0, 0.0, 1.0))
                late.header.stamp = M.ns_to_stamp(5_000_000)
                pub_t.publish(late)
        st = {kv.key: kv.value for kv in status[-1].values} if status else {}
        return st.get("outcome") == "finished" and st

    st = wait_for(answer, 60, "the 5-step episode to finish on hand-made commands")
    assert int(st["refused_inputs"]) == 3       # NaN thrust, Inf torque, stale thrust
    for m in states:
        p = m.pose.pose.position
        assert all(math.isfinite(v) for v in (p.x, p.y, p.z))
    assert abs(states[-1].pose.pose.position.z - 5.0) < 1e-3   # hover held throughout
    assert plant.alive()
    assert set(graph.stop().values()) == {0}


def test_realtime_failsafe_takes_over_and_a_restarted_controller_recovers(graph):
    from diagnostic_msgs.msg import DiagnosticStatus
    from quad_core.qos import QOS_LATCHED_READER
    import signal
    status, states = [], []
    graph.node.create_subscription(DiagnosticStatus, "status", status.append, QOS_LATCHED_READER)
    graph.node.create_subscription(Odometry, "state", states.append, QOS_LOCKSTEP)
    # Real time, hovering at 2 m: the reference is a point, so "recovered" is measurable.
    nodes = graph.start_stack(
        plant={"mode": "realtime", "duration": 600.0, "initial_position": "[0.0, 0.0, 2.0]"},
        reference={"trajectory": "hover", "position": "[0.0, 0.0, 2.0]"})
    messages = lambda: [m.message for m in status]  # noqa: E731

    def z_err():
        p = states[-1].pose.pose.position
        return math.sqrt(p.x ** 2 + p.y ** 2 + (p.z - 2.0) ** 2)

    wait_for(lambda: len(states) > 100, 60, "the plant flying")
    wait_for(lambda: z_err() < 0.01, 30, "hover at 2 m")
    nodes["mpc"].proc.send_signal(signal.SIGKILL)              # kill -9 mid-flight
    wait_for(lambda: any(m.startswith("failsafe: no torque") for m in messages()), 10,
             "failsafe taking over")
    n0 = len(states)
    wait_for(lambda: len(states) > n0 + 150, 30, "1.5 s of failsafe flight")
    for m in states[n0:]:
        q = m.pose.pose.orientation
        tilt = 2 * math.asin(min(1.0, math.hypot(q.x, q.y)))
        assert tilt < math.radians(10) and m.pose.pose.position.z > 1.0
    k = len(status)
    graph.start("quad_mpc", "controller", name="mpc_restarted")  # and start it again
    wait_for(lambda: "resumed after failsafe" in messages()[k:], 60, "normal control again")
    wait_for(lambda: z_err() < 0.01, 30, "back at the hover point")
    assert nodes["plant"].alive()
    codes = graph.stop()
    assert codes[nodes["plant"].name] == 0


def _tilt(m):
    q = m.pose.pose.orientation
    return math.degrees(2 * math.asin(min(1.0, math.hypot(q.x, q.y))))


def test_realtime_reset_mid_flight_starts_a_level_episode(graph):
    """A reset in real time: the plant holds level until commands for the new episode come
    (flown on the old episode's last commands, the vehicle would tilt to 88 deg)."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from std_srvs.srv import Trigger
    from quad_core.qos import QOS_LATCHED_READER
    status, states = [], []
    graph.node.create_subscription(DiagnosticStatus, "status", status.append, QOS_LATCHED_READER)
    graph.node.create_subscription(Odometry, "state", states.append, QOS_LOCKSTEP)
    graph.start_stack(plant={"mode": "realtime", "duration": 600.0})
    wait_for(lambda: len(states) > 300, 60, "3 s of real-time flight")
    res = graph.call(Trigger, "/plant/reset", Trigger.Request())
    assert res.success, res.message
    n0 = len(states)
    wait_for(lambda: len(states) > n0 + 400, 30, "4 s of the new episode")
    after = states[n0:]
    assert max(_tilt(m) for m in after) <= 35.0 + 1e-6
    st = {kv.key: kv.value for kv in status[-1].values}
    assert st["outcome"] == "running" and st["episode"] == "2", st
    assert set(graph.stop().values()) == {0}


def test_realtime_flood_on_the_command_topics_levels_the_vehicle_then_control_resumes(graph):
    """A foreign node flooding thrust and torque with NaN and Inf: every message on a topic
    with two publishers is refused, so the onboard failsafe flies (level, no tumble) and
    control resumes once the flood stops."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from quad_core import wire as W
    from quad_core.qos import QOS_LATCHED_READER
    status, states = [], []
    failsafe = threading.Event()

    def on_status(m):
        status.append(m)
        if m.message.startswith("failsafe"):
            failsafe.set()
    graph.node.create_subscription(DiagnosticStatus, "status", on_status, QOS_LATCHED_READER)
    graph.node.create_subscription(Odometry, "state", states.append, QOS_LOCKSTEP)
    graph.start_stack(plant={"mode": "realtime", "duration": 600.0,
                             "initial_position": "[0.0, 0.0, 2.0]"},
                      reference={"trajectory": "hover", "position": "[0.0, 0.0, 2.0]"})
    wait_for(lambda: len(states) > 200, 60, "2 s of real-time hover")
    pub_t = graph.node.create_publisher(WrenchStamped, "thrust", QOS_PUB)
    pub_q = graph.node.create_publisher(WrenchStamped, "torque", QOS_PUB)
    bad_t = W.encode_wrench(0, force=(0.0, 0.0, math.nan))
    bad_q = W.encode_wrench(0, torque=(math.inf, 0.0, 0.0))
    n0 = len(states)
    sent = 0

    def flood(seconds: float) -> None:
        nonlocal sent
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:               # ~ thousands per second
            pub_t.publish(bad_t)
            pub_q.publish(bad_q)
            sent += 2
    # Until the plant has matched the flood's publishers (discovery, slower on a loaded
    # machine) and gone to its failsafe, in bursts between which this node's executor
    # takes the plant's status; then 2 s more of flood under the failsafe.
    deadline = time.monotonic() + 60.0
    while not failsafe.wait(0.01):
        assert time.monotonic() < deadline, [m.message for m in status][-5:]
        flood(0.2)
    flood(2.0)
    n1 = len(states)
    graph.node.destroy_publisher(pub_t)
    graph.node.destroy_publisher(pub_q)
    assert max(_tilt(m) for m in states[n0:n1]) < 10.0
    wait_for(lambda: "resumed after failsafe" in [m.message for m in status], 30,
             "normal control after the flood")
    k = len(states)
    wait_for(lambda: len(states) > k + 200, 30, "2 s of control again")
    p = states[-1].pose.pose.position
    assert abs(p.z - 2.0) < 0.5 and all(_tilt(m) < 10.0 for m in states[k:])
    assert sent > 1000
    assert set(graph.stop().values()) == {0}


def test_mpc_sizes_too_slow_for_the_control_rate_are_warned_about_with_the_step_time(graph):
    mpc = graph.start("quad_mpc", "controller", {"horizon": 200, "control_horizon": 200})
    wait_for(lambda: "cannot keep the control rate" in mpc.log_tail(), 120,
             "the MPC's warning")
    assert "ms here, more than the 10 ms sample time" in mpc.log_tail()
    assert set(graph.stop().values()) == {0}

"""The estimator node over DDS: lockstep on imu + episode_time (and the pose on its steps),
state with covariance out, bad sensor data (NaN IMU, frozen IMU, a pose jump) gated and
counted on /diagnostics, an unhealthy filter reported as a fault."""
from __future__ import annotations

import math
import random
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, TimeReference

from harness import wait_for
from quad_core import messages as M
from quad_core import wire as W
from quad_core.qos import QOS_LOCKSTEP

START = 1_000_000_000
STEP = 10_000_000
LATENCY = 20_000_000     # the pose's (the node's default), two steps


def statuses(diags, name="/estimator"):
    out = {}
    for arr in diags:
        for st in arr.status:
            if st.name == name:
                out = {kv.key: kv.value for kv in st.values}
    return out


def test_estimator_gates_bad_sensor_data_and_reports_it(graph):
    proc = graph.start("quad_estimator", "estimator")
    n = graph.node
    pubs = {t: n.create_publisher(c, t, QOS_LOCKSTEP) for t, c in
            (("imu", Imu), ("episode_time", TimeReference), ("pose", PoseWithCovarianceStamped))}
    states, diags = [], []
    n.create_subscription(Odometry, "state", states.append, QOS_LOCKSTEP)
    n.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    wait_for(lambda: all(p.get_subscription_count() for p in pubs.values()), 30,
             "the estimator subscribed")
    rng = random.Random(1)
    last = {}

    def send(k, imu=None, pose=(0.0, 0.0, 1.0)):
        t = START + k * STEP
        g, a = imu or ([rng.gauss(0.0, 5e-4) for _ in range(3)],
                       [rng.gauss(0.0, 7e-3), rng.gauss(0.0, 7e-3), 9.81 + rng.gauss(0.0, 7e-3)])
        last["imu"] = (g, a)
        if k % 2 == 0:      # a frame every 20 ms from the start, acquired 20 ms before
            pubs["pose"].publish(M.pose_to_cov_msg(t - LATENCY, pose, (1.0, 0.0, 0.0, 0.0),
                                                   4e-8, 1e-6))
        pubs["episode_time"].publish(W.encode_time_reference(t, START, "episode 1"))
        pubs["imu"].publish(M.imu_to_msg(t, g, a, 0.0, 0.0))
        return t

    def step(k, **kw):
        t = send(k, **kw)
        sent = time.monotonic()

        def answered():
            nonlocal sent
            if any(M.stamp_ns(m.header.stamp) == t for m in list(states)):
                return True
            if time.monotonic() - sent > 0.5:     # as the plant re-sends an unanswered tick
                sent = time.monotonic()
                send(k, **kw)
            return False
        wait_for(answered, 30, f"the state of step {k}")
        return next(m for m in states if M.stamp_ns(m.header.stamp) == t)

    for k in range(6):
        st = step(k)
    assert abs(st.pose.pose.position.z - 1.0) < 2e-3
    assert 0.0 < st.pose.covariance[0] < 1e-6 and 0.0 < st.twist.covariance[0] < 1e-2
    step(6, pose=(0.0, 0.0, 1.5))                       # a 0.5 m jump: gated
    held = last["imu"]
    st = step(7, imu=([math.nan] * 3, [0.0, 0.0, 9.81]))  # NaN: the previous sample held
    assert math.isfinite(st.pose.pose.position.z)
    step(8, imu=held)                                    # bit-identical to it: frozen
    for k in range(9, 115):                              # past the next health report (1 s)
        st = step(k)
    assert abs(st.pose.pose.position.z - 1.0) < 2e-3

    def reported():
        s = statuses(diags)
        return (s.get("refused: pose: innovation beyond the gate") == "1"
                and s.get("refused: imu: not finite (previous sample held)") == "1"
                and s.get("refused: imu: frozen (sample repeated)") == "1"
                and any(k.startswith("fault: filter not healthy") for k in s)
                and "std_position" in s)
    wait_for(reported, 20, "the refusals and the filter's health on /diagnostics")
    assert graph.stop()[proc.name] == 0

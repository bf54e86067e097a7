"""The QoS profiles of the stack's topics and the steady clock its I/O timers run on."""
from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Timers that pace I/O or watch for silence run on the steady clock, also under
# use_sim_time: they must fire while simulated time stands still (before the first step, a
# plant waiting for its controllers, a flight that ended). What the nodes stamp
# (/diagnostics) uses the node's clock: simulated time under use_sim_time (the plant's own,
# or the latest step's stamp, quad_core.step_clock).
STEADY = Clock(clock_type=ClockType.STEADY_TIME)

# Lockstep traffic: nothing may be lost, one message per topic is in flight at a time.
QOS_LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                          reliability=ReliabilityPolicy.RELIABLE)
# Publishers of lockstep topics are volatile, as tools expect of sensor-style topics: a late
# subscriber (ros2 topic echo, RViz, Foxglove) gets the current message and no history. The
# writer keeps its last 1000 samples (10 s of flight at 100 Hz) only so the reliable
# protocol can re-send to a matched reader that fell behind (descheduled on a loaded machine:
# 1000 covers a ~1 s stall at 10x real time). A recorder's completeness comes from the
# lockstep contract: the plant waits for its acknowledgement (record_window) and a step it
# missed is sent again from the publisher's ReplayCache.
QOS_LOCKSTEP_PUB = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                              reliability=ReliabilityPolicy.RELIABLE)
# Other published topics (path, markers, hand-made inputs in tests): volatile too.
QOS_PUB = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                     reliability=ReliabilityPolicy.RELIABLE)
# Latched status: a late joiner gets the last one.
QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# A reader that must see every change of a latched topic (the recorder, a test waiting for
# one transition): compatible with QOS_LATCHED writers, it still gets only the last sample
# as a late joiner, but keeps what arrives while its executor is busy (the plant can publish
# three statuses within a few ms: a publisher leaving, the failsafe handing back, a step's).
QOS_LATCHED_READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)

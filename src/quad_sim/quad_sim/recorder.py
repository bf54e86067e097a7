"""Records what crosses the graph into a flight table (quad_sim.metrics.COLUMNS).

Attach to any node: it subscribes to the stack's topics (relative names, so the node's
namespace applies), files every message under its stamp and joins them into rows. The
launcher uses it for the run folder, the GA tuner to score episodes.
"""
from __future__ import annotations

import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState, TimeReference
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_sim import messages as M
from quad_sim.metrics import COLUMNS
from quad_sim.node_tools import QOS_LATCHED, QoSProfile
from rclpy.qos import DurabilityPolicy
from quad_sim.rotation import quat_to_euler

# Deep reliable queues: the recorder is off the lockstep path and may lag behind it.
QOS_RECORD = QoSProfile(depth=2000, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class FlightRecorder:
    def __init__(self, node, prefix: str = ""):
        self.node = node
        self.lock = threading.Lock()
        self.status = {}
        self.status_seq = 0
        self.clear()
        p = prefix
        self.subs = {}

        def sub(msg_type, topic, cb, qos):
            self.subs[topic] = node.create_subscription(msg_type, topic, cb, qos)
        sub(Odometry, p + "state", lambda m: self._state(m, "state"), QOS_RECORD)
        sub(Odometry, p + "ground_truth", lambda m: self._state(m, "truth"), QOS_RECORD)
        sub(MultiDOFJointTrajectory, p + "reference", self._ref, QOS_RECORD)
        sub(QuaternionStamped, p + "attitude_setpoint", self._sp, QOS_RECORD)
        sub(WrenchStamped, p + "thrust", self._thrust, QOS_RECORD)
        sub(WrenchStamped, p + "torque", self._torque, QOS_RECORD)
        sub(JointState, p + "rotor_speeds", self._rotors, QOS_RECORD)
        sub(TimeReference, p + "episode_time", self._episode, QOS_RECORD)
        sub(DiagnosticStatus, p + "status", self._status, QOS_LATCHED)

    def connected(self) -> bool:
        """True once every lockstep topic has a matched publisher (ground_truth is
        optional): from then on nothing of a flight is lost."""
        return all(s.get_publisher_count() > 0 for t, s in self.subs.items()
                   if not t.endswith(("ground_truth", "status")))

    def complete(self, ns: int) -> bool:
        """True once every lockstep topic's message stamped ``ns`` has arrived (the last
        step of a flight: the state may come before its reference or commands)."""
        with self.lock:
            return all(ns in self.data[k] for k in ("state", "ref", "sp", "thrust", "torque",
                                                     "rotors"))

    def clear(self) -> None:
        with self.lock:
            self.data = {k: {} for k in ("state", "truth", "ref", "sp", "thrust", "torque",
                                         "rotors")}
            self.episode_start = {}
            self.last_stamp = -1

    def _put(self, key, msg, value):
        ns = M.stamp_ns(msg.header.stamp)
        with self.lock:
            self.data[key][ns] = value
            if key == "state" and ns > self.last_stamp:
                self.last_stamp = ns

    def _state(self, msg, key):
        st, why = M.state_from_msg(msg)
        if st is not None:
            self._put(key, msg, (*st.position, *st.velocity, *st.euler(), *st.omega))

    def _ref(self, msg):
        r, why = M.reference_from_msg(msg)
        if r is not None:
            self._put("ref", msg, (*r.position, *r.velocity, r.yaw))

    def _sp(self, msg):
        q = msg.quaternion
        self._put("sp", msg, quat_to_euler(q.w, q.x, q.y, q.z))

    def _thrust(self, msg):
        self._put("thrust", msg, msg.wrench.force.z)

    def _torque(self, msg):
        t = msg.wrench.torque
        self._put("torque", msg, (t.x, t.y, t.z))

    def _rotors(self, msg):
        self._put("rotors", msg, tuple(msg.velocity))

    def _episode(self, msg):
        with self.lock:
            self.episode_start[M.stamp_ns(msg.header.stamp)] = M.stamp_ns(msg.time_ref)

    def _status(self, msg):
        with self.lock:
            self.status = {kv.key: kv.value for kv in msg.values}
            self.status["message"] = msg.message
            self.status_seq += 1

    def table(self, episode_start_ns: int | None = None) -> np.ndarray:
        """Rows (COLUMNS) for every stamp with a state and a reference; t is episode time.

        Uses the ground truth where the plant publishes one (sensor noise on)."""
        with self.lock:
            d = {k: dict(v) for k, v in self.data.items()}
            starts = dict(self.episode_start)
        truth = d["truth"]
        states = truth if truth else d["state"]
        if episode_start_ns is None:
            episode_start_ns = max(starts.values()) if starts else min(states, default=0)
        nan4 = (np.nan,) * 4
        rows = []
        for ns in sorted(states):
            if ns < episode_start_ns or ns not in d["ref"]:
                continue
            rows.append((
                (ns - episode_start_ns) * 1e-9, *states[ns], *d["ref"][ns],
                *d["sp"].get(ns, (np.nan,) * 3), d["thrust"].get(ns, np.nan),
                *d["torque"].get(ns, (np.nan,) * 3), *d["rotors"].get(ns, nan4)))
        return np.array(rows, dtype=float).reshape(-1, len(COLUMNS))


def write_csv(path, table: np.ndarray) -> None:
    np.savetxt(path, table, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.9g")


def read_csv(path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)

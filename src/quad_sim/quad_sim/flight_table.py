"""The flight table (quad_sim.metrics.COLUMNS) from the stack's messages, without rclpy.

Every message is filed under its stamp; rows join the messages of one stamp. The messages
may be rclpy's or any object with the same fields (e.g. decoded by mcap_ros2 from a
recording): the launcher's live recorder (quad_sim.recorder.FlightRecorder) and the MCAP
reader (quad_sim.bag.read_table) share this code, so both give the same table.
"""
from __future__ import annotations

import threading

import numpy as np

from quad_sim import messages as M
from quad_sim.metrics import COLUMNS
from quad_sim.rotation import quat_to_euler

KEYS = ("state", "truth", "ref", "sp", "thrust", "torque", "rotors")
# Every lockstep topic has a message for the last step of a flight.
LOCKSTEP_KEYS = ("state", "ref", "sp", "thrust", "torque", "rotors")


class FlightTable:
    def __init__(self):
        self.lock = threading.Lock()
        self.status = {}
        self.status_seq = 0
        self.clear()

    def clear(self) -> None:
        with self.lock:
            self.data = {k: {} for k in KEYS}
            self.episode_start = {}
            self.last_stamp = -1

    def handler(self, topic: str):
        """The callback for a topic (last name component) of the stack."""
        return {"state": lambda m: self.on_state(m, "state"),
                "ground_truth": lambda m: self.on_state(m, "truth"),
                "reference": self.on_reference, "attitude_setpoint": self.on_setpoint,
                "thrust": self.on_thrust, "torque": self.on_torque,
                "rotor_speeds": self.on_rotors, "episode_time": self.on_episode,
                "status": self.on_status}[topic]

    def complete(self, ns: int) -> bool:
        """True once every lockstep topic's message stamped ``ns`` has arrived (the last
        step of a flight: the state may come before its reference or commands)."""
        with self.lock:
            return all(ns in self.data[k] for k in LOCKSTEP_KEYS)

    def _put(self, key, msg, value):
        ns = M.stamp_ns(msg.header.stamp)
        with self.lock:
            self.data[key][ns] = value
            if key == "state" and ns > self.last_stamp:
                self.last_stamp = ns

    def on_state(self, msg, key="state"):
        st, _ = M.state_from_msg(msg)
        if st is not None:
            self._put(key, msg, (*st.position, *st.velocity, *st.euler(), *st.omega))

    def on_reference(self, msg):
        r, _ = M.reference_from_msg(msg)
        if r is not None:
            self._put("ref", msg, (*r.position, *r.velocity, r.yaw))

    def on_setpoint(self, msg):
        q = msg.quaternion
        self._put("sp", msg, quat_to_euler(q.w, q.x, q.y, q.z))

    def on_thrust(self, msg):
        self._put("thrust", msg, msg.wrench.force.z)

    def on_torque(self, msg):
        t = msg.wrench.torque
        self._put("torque", msg, (t.x, t.y, t.z))

    def on_rotors(self, msg):
        self._put("rotors", msg, tuple(msg.velocity))

    def on_episode(self, msg):
        with self.lock:
            self.episode_start[M.stamp_ns(msg.header.stamp)] = M.stamp_ns(msg.time_ref)

    def on_status(self, msg):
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

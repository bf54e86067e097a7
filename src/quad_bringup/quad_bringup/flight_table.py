"""The flight table (quad_bringup.metrics.COLUMNS) from the stack's serialized messages.

Every message is filed under its stamp; rows join the messages of one stamp. The launcher's
live recorder (quad_bringup.recorder.FlightRecorder) and the MCAP reader
(quad_bringup.bag.read_table) hand it the same bytes, so both give the same table.
"""
from __future__ import annotations

import math
import threading

import numpy as np

from quad_core import contract as C
from quad_core import wire as W
from quad_core.contract import check_attitude
from quad_bringup.metrics import COLUMNS
from quad_core.rotation import quat_to_euler

# The contract's name for the topic the table reads the episode starts from (Topic.table);
# every other table name is a column group of the rows, filed by stamp.
EPISODE = "episode"
# The topics (last name component) the table is made of, and their table names.
TOPICS = tuple(C.TABLE)
KEY_TOPIC = {key: topic for topic, key in C.TABLE.items() if key != EPISODE}
KEYS = tuple(KEY_TOPIC)
# Every lockstep topic has a message for the last step of a flight.
LOCKSTEP_KEYS = tuple(k for k, t in KEY_TOPIC.items() if C.BY_NAME[t].stepped)


def recorded_lockstep(keys) -> tuple:
    """The lockstep keys among table ``keys`` (ValueError for a key the table has not)."""
    unknown = set(keys) - set(KEYS)
    if unknown:
        raise ValueError(f"no table key {', '.join(sorted(unknown))} (the keys: "
                         f"{', '.join(KEYS)})")
    return tuple(k for k in LOCKSTEP_KEYS if k in keys)


def _nothing(*_) -> None:
    pass


class FlightTable:
    """``on_filed(key, ns)`` is told of each new stamp a key files, ``on_started(ns)`` of
    each episode start seen (quad_bringup.steps.StepKeeper keeps every step from them).
    ``keys``: the table keys recorded (default all); a flight is complete on the lockstep
    ones among them, and the columns of the others are NaN."""

    def __init__(self, keys=None):
        self.lockstep_keys = LOCKSTEP_KEYS if keys is None else recorded_lockstep(keys)
        self.lock = threading.Lock()
        self.status = {}
        self.status_seq = 0
        self.status_changed = threading.Event()     # set at each status (a waiter clears it)
        self.on_filed = _nothing
        self.on_started = _nothing
        self.clear()

    def clear(self) -> None:
        with self.lock:
            self.data = {k: {} for k in KEYS}
            self.episode_starts = set()     # time_ref of every episode seen
            self.truth_seen = False
            self.last_stamp = -1
            self.newest = dict.fromkeys(KEYS, -1)   # per topic: the latest stamp filed
            self.conflicts = 0
            self.estimation = EstimationErrors()

    def handler(self, topic: str):
        """The callback for a topic (last name component) of the stack: serialized bytes
        (quad_core.wire) for the stepped topics, the message object for ``status``."""
        if topic == "status":
            return self.on_status
        return {"state": lambda b: self.on_state(b, "state"),
                "truth": lambda b: self.on_state(b, "truth"),
                "ref": self.on_reference, "sp": self.on_setpoint,
                "thrust": self.on_thrust, "torque": self.on_torque,
                "rotors": self.on_rotors, EPISODE: self.on_episode}[C.TABLE[topic]]

    def complete(self, ns: int) -> bool:
        """True once every lockstep topic's message stamped ``ns`` has arrived (the last
        step of a flight: the state may come before its reference or commands)."""
        with self.lock:
            return all(ns in self.data[k] for k in self.lockstep_keys)

    def missing(self, start_ns: int, end_ns: int, period_ns: int) -> dict:
        """Per lockstep key, the steps start..end (inclusive) that have no message yet."""
        steps = range(start_ns, end_ns + 1, period_ns)
        with self.lock:
            return {k: [ns for ns in steps if ns not in self.data[k]]
                    for k in self.lockstep_keys if any(ns not in self.data[k] for ns in steps)}

    def _put_ns(self, key, ns, value):
        """File a value; the first one for a stamp stays (a re-sent tick repeats the same
        message; a different value for a filed stamp is counted in ``conflicts``)."""
        with self.lock:
            d = self.data[key]
            old = d.get(ns)
            if old is not None:
                if old != value:
                    self.conflicts += 1
                return
            d[ns] = value
            if key == "state" and ns > self.last_stamp:
                self.last_stamp = ns
            self.newest[key] = max(self.newest[key], ns)
        self.on_filed(key, ns)

    def settled_ns(self) -> int:
        """Every lockstep topic has filed a message at or after this stamp. Each topic's
        messages come in stamp order (reliable, one writer), so the rows before it will not
        gain a message any more: they can be taken (-1 before every topic has one)."""
        with self.lock:
            return min(self.newest[k] for k in self.lockstep_keys)

    # One decoder per topic, on the serialized message (the values are the floats sent; no
    # rclpy message object is built: ~40 us for an Odometry). Each returns whether the bytes
    # were a valid message of the topic (False: not filed; a recorder leaves it out of the
    # recording too).
    def on_state(self, b, key="state"):
        ns, st, _ = W.decode_state(b)
        if st is None:
            return False
        self._put_ns(key, ns, (*st.position, *st.velocity, *st.euler(), *st.omega))
        return True

    def on_reference(self, b):
        ns, r, _ = W.decode_reference(b)
        if r is None:
            return False
        self._put_ns("ref", ns, (*r.position, *r.velocity, r.yaw))
        return True

    def on_setpoint(self, b):
        got = W.read_quaternion(b)
        if got is None or check_attitude(got[1])[0] is None:
            return False
        self._put_ns("sp", got[0], quat_to_euler(*got[1]))     # as sent, not normalised
        return True

    def on_thrust(self, b):
        got = W.read_wrench(b)
        if got is None or not all(map(math.isfinite, got[1])):
            return False
        self._put_ns("thrust", got[0], got[1][2])
        return True

    def on_torque(self, b):
        got = W.read_wrench(b)
        if got is None or not all(map(math.isfinite, got[1])):
            return False
        self._put_ns("torque", got[0], got[1][3:6])
        return True

    def on_rotors(self, b):
        got = W.read_joint_velocities(b)
        if got is None or len(got[1]) != 4 or not all(map(math.isfinite, got[1])):
            return False
        self._put_ns("rotors", got[0], got[1])
        return True

    def on_episode(self, b):
        _, tick, _ = W.decode_time_reference(b)
        if tick is None:
            return False
        with self.lock:
            self.episode_starts.add(tick[1])
        self.on_started(tick[1])
        return True

    def on_status(self, msg):
        with self.lock:
            self.status = {kv.key: kv.value for kv in msg.values}
            self.status["message"] = msg.message
            self.status_seq += 1
        self.status_changed.set()

    def table(self, episode_start_ns: int | None = None) -> np.ndarray:
        """Rows (COLUMNS) for every stamp with a state and a reference; t is episode time
        (from ``episode_start_ns``, default: the latest episode's start).

        Uses the ground truth where the plant publishes one (sensor noise on)."""
        with self.lock:
            d = {k: dict(v) for k, v in self.data.items()}
            starts = set(self.episode_starts)
            truth = self.truth_seen or bool(d["truth"])
        states = d["truth"] if truth else d["state"]
        if episode_start_ns is None:
            episode_start_ns = max(starts) if starts else min(states, default=0)
        return _rows(d, states, episode_start_ns, sorted(states))

    def estimation_errors(self, episode_start_ns: int) -> dict:
        """EstimationErrors.summary() of the episode from ``episode_start_ns`` held here
        (state against ground_truth; {} without a ground truth)."""
        e = EstimationErrors()
        with self.lock:
            d = {k: dict(self.data[k]) for k in ("state", "truth")}
        e.add(d["state"], d["truth"], sorted(d["truth"]), episode_start_ns)
        return e.summary()

    def take_rows(self, before_ns: int | None = None) -> np.ndarray:
        """The rows of ``table()`` for the stamps before ``before_ns`` (all if None), and
        forget those stamps: a long flight is handed over as it goes instead of being held
        message by message (the launcher keeps ~250 bytes per step instead of ~2 kB).
        Nothing is taken before the first episode's start is known."""
        with self.lock:
            if not self.episode_starts:
                return np.zeros((0, len(COLUMNS)))
            start = max(self.episode_starts)
            self.truth_seen = self.truth_seen or bool(self.data["truth"])
            d = self.data
            states = d["truth"] if self.truth_seen else d["state"]
            stamps = sorted(ns for ns in states if before_ns is None or ns < before_ns)
            rows = _rows(d, states, start, stamps)
            if self.truth_seen:
                self.estimation.add(d["state"], d["truth"], stamps, start)
            for v in d.values():
                for ns in [ns for ns in v if before_ns is None or ns < before_ns]:
                    del v[ns]
        return rows


class EstimationErrors:
    """state - ground_truth per stamp (the estimator's error when it publishes state, the
    sensor noise when the plant adds it): max |e| and RMS of position (m), velocity (m/s)
    and Euler angles (rad, wrapped), per axis, over t >= 5 s of the episode."""

    NAMES = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw")
    AFTER_NS = 5_000_000_000

    def __init__(self):
        self.n = 0
        self.max = np.zeros(9)
        self.sq = np.zeros(9)

    def add(self, state: dict, truth: dict, stamps, start_ns: int) -> None:
        ks = [ns for ns in stamps if ns - start_ns >= self.AFTER_NS and ns in state
              and ns in truth]
        if not ks:
            return
        e = np.array([state[ns][:9] for ns in ks]) - np.array([truth[ns][:9] for ns in ks])
        e[:, 6:] = (e[:, 6:] + np.pi) % (2.0 * np.pi) - np.pi
        self.n += len(ks)
        self.max = np.maximum(self.max, np.abs(e).max(axis=0))
        self.sq += (e * e).sum(axis=0)

    def summary(self) -> dict:
        """{} before any; else estimation_max_abs_err_<axis>, estimation_rms_err_<axis>."""
        if not self.n:
            return {}
        rms = np.sqrt(self.sq / self.n)
        out = {f"estimation_max_abs_err_{k}": float(v) for k, v in zip(self.NAMES, self.max)}
        out.update({f"estimation_rms_err_{k}": float(v) for k, v in zip(self.NAMES, rms)})
        return out


def _rows(d: dict, states: dict, episode_start_ns: int, stamps) -> np.ndarray:
    nan3, nan4 = (np.nan,) * 3, (np.nan,) * 4
    ref, sp, thrust, torque, rotors = d["ref"], d["sp"], d["thrust"], d["torque"], d["rotors"]
    rows = [((ns - episode_start_ns) * 1e-9, *states[ns], *ref[ns], *sp.get(ns, nan3),
             thrust.get(ns, np.nan), *torque.get(ns, nan3), *rotors.get(ns, nan4))
            for ns in stamps if ns >= episode_start_ns and ns in ref]
    return np.array(rows, dtype=float).reshape(-1, len(COLUMNS))

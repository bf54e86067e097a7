"""quad_core.wire against rclpy's own serialization: the nodes' serialized bytes are the
messages quad_core.messages builds, and the raw decoders read what any publisher sends exactly
as the *_from_msg functions read the message objects (values, stamps, refusals)."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from quad_core.rotation import euler_to_quat
from quad_core.types import AttitudeCommand, Reference, VehicleState
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, TimeReference
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_core import messages as M
from quad_core import wire as W

RNG = np.random.default_rng(70)
STAMPS = [0, 10_000_000, 1_234_567_890_123, 2**31 * 1_000_000_000 - 1]


def rand(n, scale=3.0):
    return tuple(float(v) for v in RNG.uniform(-scale, scale, n))


def rand_state(t):
    q = np.array(rand(4))
    return VehicleState(t, rand(3), rand(3), tuple(float(v) for v in q / np.linalg.norm(q)),
                        rand(3))


@pytest.mark.parametrize("ns", STAMPS)
def test_encoders_give_the_messages_of_the_typed_conversions(ns):
    stamp = M.ns_to_stamp(ns)
    for _ in range(20):
        s = rand_state(ns * 1e-9)
        assert deserialize_message(W.encode_state(ns, s), Odometry) == \
            M.state_to_msg(s, stamp=stamp)
        omega, effort = rand(4, 500.0), rand(4, 10.0)
        js = M.rotors_to_msg(0.0, omega, stamp=stamp)
        js.effort = list(effort)
        assert deserialize_message(W.encode_rotors(ns, omega, effort), JointState) == js
        r = Reference(ns * 1e-9, rand(3), rand(3), rand(3), rand(1)[0], rand(1)[0])
        assert deserialize_message(W.encode_reference(stamp.sec, stamp.nanosec, r),
                                   MultiDOFJointTrajectory) == \
            M.reference_to_msg(r, stamp=stamp)
        roll, pitch, yaw = rand(3, 1.0)
        assert deserialize_message(W.encode_attitude(ns, roll, pitch, yaw),
                                   QuaternionStamped) == \
            M.attitude_to_msg(AttitudeCommand(0.0, roll, pitch, yaw), stamp=stamp)
        f, tq = rand(3), rand(3)
        assert deserialize_message(W.encode_wrench(ns, force=f, torque=tq), WrenchStamped) \
            == M.wrench_to_msg(0.0, force=f, torque=tq, stamp=stamp)
    assert deserialize_message(W.encode_clock(ns), Clock) == Clock(clock=stamp)
    tr = TimeReference(time_ref=M.ns_to_stamp(ns // 3), source="episode 12")
    tr.header.stamp = stamp
    assert deserialize_message(W.encode_time_reference(ns, ns // 3, "episode 12"),
                               TimeReference) == tr


def test_padding_is_zero_and_sizes_are_those_of_rclpy():
    s = rand_state(1.0)
    b = W.encode_state(10, s)
    assert len(b) == len(serialize_message(M.state_to_msg(s))) == 724
    assert b[4 + 18:4 + 20] == b"\0\0"              # after "world\0"


def frames(n):
    """Frame ids of every length mod 8, so every alignment case of the readers is hit."""
    return ["", "w", "ab", "odom", "map_12", "base_lnk", "some/frame", "a" * 13][:n]


@pytest.mark.parametrize("frame", frames(8))
def test_decoders_read_what_rclpy_writes_as_the_typed_conversions_do(frame):
    for ns in STAMPS:
        stamp = M.ns_to_stamp(ns)
        odom = M.state_to_msg(rand_state(0.0), stamp=stamp)
        odom.header.frame_id, odom.child_frame_id = frame, frame[::-1] + "x"
        odom.pose.covariance = list(rand(36))
        assert W.decode_state(serialize_message(odom)) == (ns, *M.state_from_msg(odom))

        js = JointState()
        js.header.stamp, js.header.frame_id = stamp, frame
        js.name = [frame + str(i) for i in range(len(frame) % 5)]
        js.position = list(rand(len(frame) % 3))
        js.velocity = list(rand(4, 400.0))
        js.effort = list(rand(len(frame) % 2))
        assert W.decode_rotors(serialize_message(js)) == (ns, *M.rotors_from_msg(js))

        ref = M.reference_to_msg(Reference(0.0, rand(3), rand(3), rand(3), rand(1)[0],
                                           rand(1)[0]), stamp=stamp)
        ref.header.frame_id = frame
        ref.joint_names = [frame] * (len(frame) % 3)
        ref.points[0].velocities[0].angular.x = 0.3
        assert W.decode_reference(serialize_message(ref)) == \
            (ns, *M.reference_from_msg(ref))

        q = QuaternionStamped()
        q.header.stamp, q.header.frame_id = stamp, frame
        (q.quaternion.w, q.quaternion.x, q.quaternion.y, q.quaternion.z) = \
            euler_to_quat(*rand(3, 1.0))
        assert W.decode_attitude(serialize_message(q)) == (ns, *M.attitude_from_msg(q))

        w = M.wrench_to_msg(0.0, force=(0.0, 0.0, 17.0), torque=rand(3, 0.5), stamp=stamp)
        w.header.frame_id = frame
        b = serialize_message(w)
        assert W.decode_thrust(b, 33.9) == (ns, *M.thrust_from_msg(w, 33.9))
        assert W.decode_torque(b) == (ns, *M.torque_from_msg(w))

        tr = TimeReference(time_ref=M.ns_to_stamp(ns // 2), source=frame)
        tr.header.stamp, tr.header.frame_id = stamp, frame
        assert W.decode_time_reference(serialize_message(tr)) == \
            (ns, ((stamp.sec, stamp.nanosec), ns // 2), None)


def test_an_empty_sequence_that_ends_the_message_needs_no_padding():
    js = JointState(name=["abc"], velocity=[1.0, 2.0, 3.0, 4.0])      # effort empty, last
    b = serialize_message(js)
    assert len(b) == 84                  # rclpy pads the empty effort to 8; DDS sends 80
    assert W.decode_rotors(b[:80]) == W.decode_rotors(b) == (0, (1.0, 2.0, 3.0, 4.0), None)


def test_bad_values_are_refused_with_the_reasons_of_the_typed_conversions():
    nan = math.nan
    bad_states = [VehicleState(0.0, (nan, 0.0, 0.0)), VehicleState(0.0, (0, 0, 1e9)),
                  VehicleState(0.0, velocity=(0, math.inf, 0)),
                  VehicleState(0.0, omega=(0, 0, 1e4))]
    for s in bad_states:
        msg = M.state_to_msg(s)
        got = W.decode_state(serialize_message(msg))
        assert got[1:] == M.state_from_msg(msg) and got[1] is None and got[2]
    odom = M.state_to_msg(VehicleState(0.0))
    odom.pose.pose.orientation.w = 3.0
    assert W.decode_state(serialize_message(odom))[1:] == M.state_from_msg(odom)
    js = JointState(velocity=[1.0, 2.0, 3.0])
    assert W.decode_rotors(serialize_message(js))[1:] == \
        (None, "rotor_speeds: expected 4 velocities, got 3")
    js.velocity = [1.0, 2.0, nan, 4.0]
    assert W.decode_rotors(serialize_message(js))[1:] == M.rotors_from_msg(js)
    two = M.reference_to_msg(Reference())
    two.points = two.points * 2
    assert W.decode_reference(serialize_message(two))[1:] == \
        (None, "reference: expected 1 point, got 2")
    for field in ("transforms", "velocities", "accelerations"):
        r = M.reference_to_msg(Reference())
        setattr(r.points[0], field, [])
        assert W.decode_reference(serialize_message(r))[1:] == M.reference_from_msg(r)
        assert W.decode_reference(serialize_message(r))[1] is None
    big = M.reference_to_msg(Reference(0.0, (0.0, 0.0, 1e9)))
    assert W.decode_reference(serialize_message(big))[1:] == M.reference_from_msg(big)
    q = QuaternionStamped()
    q.quaternion.w = 3.0
    assert W.decode_attitude(serialize_message(q))[1:] == M.attitude_from_msg(q)
    w = M.wrench_to_msg(0.0, force=(0.0, 0.0, nan), torque=(math.inf, 0.0, 0.0))
    b = serialize_message(w)
    assert W.decode_thrust(b, 33.9)[1:] == M.thrust_from_msg(w, 33.9)
    assert W.decode_torque(b)[1:] == M.torque_from_msg(w)


def test_malformed_bytes_are_refused_never_raised():
    good = [W.encode_state(5, rand_state(0.0)), W.encode_rotors(5, rand(4), rand(4)),
            W.encode_reference(0, 5, Reference()), W.encode_attitude(5, 0.1, 0.2, 0.3),
            W.encode_wrench(5), W.encode_time_reference(5, 0, "episode 1")]
    decoders = [W.decode_state, W.decode_rotors, W.decode_reference, W.decode_attitude,
                W.decode_torque, W.decode_time_reference]
    for b, dec in zip(good, decoders):
        assert dec(b)[2] is None
        for cut in range(0, len(b) - 1, 3):
            _, value, why = dec(b[:cut])
            assert value is None and why.endswith("malformed message"), (dec, cut)
        garbage = bytes(RNG.integers(0, 256, len(b), dtype=np.uint8))
        _, value, why = dec(garbage)           # anything but an exception
        assert why or value is not None
        assert dec(b"\x00\x01\x00\x00" + b"\xff" * 40)[2]     # huge lengths/counts


def test_big_endian_cdr_is_read_too():
    body = struct.pack(">iI", 3, 7) + struct.pack(">I", 10) + b"base_link\0" + b"\0\0" \
        + struct.pack(">6d", 0.0, 0.0, 12.5, 0.1, -0.2, 0.3)
    b = b"\x00\x00\x00\x00" + body
    assert W.decode_thrust(b, 33.9) == (3_000_000_007, 12.5, None)
    assert W.decode_torque(b) == (3_000_000_007, (0.1, -0.2, 0.3), None)

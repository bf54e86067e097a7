"""quad_core.contract is the one definition both encodings follow: every topic's type is a
real interface, and what quad_core.messages builds and quad_core.wire writes for a topic is a
message of the contract's type, in the contract's frame (rclpy's own deserialization)."""
from __future__ import annotations

import math

import pytest
from rclpy.serialization import deserialize_message

from quad_core import contract as C
from quad_core import messages as M
from quad_core import wire as W
from quad_core.types import AttitudeCommand, Reference, VehicleState

NS = 1_234_567_890
STATE = VehicleState(1.23, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0),
                     (0.01, 0.02, 0.03))
REF = Reference(1.23, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), (0.0, 0.0, 0.1), 0.5, 0.0)


def typed(topic: str):
    stamp = M.ns_to_stamp(NS)
    return {
        "state": lambda: M.state_to_msg(STATE, stamp=stamp),
        "rotor_speeds": lambda: M.rotors_to_msg(0.0, (400.0,) * 4, stamp=stamp),
        "reference": lambda: M.reference_to_msg(REF, stamp=stamp),
        "attitude_setpoint": lambda: M.attitude_to_msg(AttitudeCommand(1.23, 0.1, -0.1, 0.5,
                                                                       17.0), stamp=stamp),
        "thrust": lambda: M.wrench_to_msg(0.0, force=(0.0, 0.0, 17.0), stamp=stamp),
        "torque": lambda: M.wrench_to_msg(0.0, torque=(0.1, 0.2, 0.3), stamp=stamp),
    }.get(topic)


def raw(topic: str):
    return {
        "clock": lambda: W.encode_clock(NS),
        "episode_time": lambda: W.encode_time_reference(NS, 0, "episode 1"),
        "state": lambda: W.encode_state(NS, STATE),
        "rotor_speeds": lambda: W.encode_rotors(NS, (400.0,) * 4, (4.0,) * 4),
        "reference": lambda: W.encode_reference(*divmod(NS, 1_000_000_000), REF),
        "attitude_setpoint": lambda: W.encode_attitude(NS, 0.1, -0.1, 0.5),
        "thrust": lambda: W.encode_wrench(NS, force=(0.0, 0.0, 17.0)),
        "torque": lambda: W.encode_wrench(NS, torque=(0.1, 0.2, 0.3)),
    }.get(topic)


def test_every_topic_has_a_real_type_and_one_of_the_graphs_nodes_as_publisher():
    names = [t.name for t in C.TOPICS]
    assert len(names) == len(set(names))
    for t in C.TOPICS:
        assert isinstance(M.message_type(t.name)(), M.message_type(t.name))
        assert t.publisher in (C.PLANT, C.REFERENCE, C.POSITION_LOOP, C.ATTITUDE_LOOP,
                               C.RECORDER)
        assert not t.name.startswith("/")
    assert C.STEPPED == ("clock", "episode_time", "state", "rotor_speeds", "reference",
                         "attitude_setpoint", "thrust", "torque", "imu")


# The lockstep path's own encoding (the sensors' messages are rclpy-serialized).
@pytest.mark.parametrize("topic", [t for t in C.STEPPED if not C.BY_NAME[t].sensors])
def test_both_encodings_of_a_stepped_topic_are_the_contracts_message(topic):
    cls = M.message_type(topic)
    frame = C.BY_NAME[topic].frame
    encode = raw(topic)
    assert encode is not None, f"quad_core.wire has no encoder for {topic}"
    msg = deserialize_message(encode(), cls)
    if frame:
        assert msg.header.frame_id == frame
    if hasattr(msg, "header"):
        assert M.stamp_ns(msg.header.stamp) == NS
    build = typed(topic)
    if build is not None:
        obj = build()
        assert type(obj) is cls and obj.header.frame_id == frame
        if topic == "rotor_speeds":
            obj.effort = [4.0] * 4
        assert obj == msg          # (rclpy leaves padding bytes unset: compare messages)


def test_the_checks_refuse_what_is_outside_the_bounds():
    assert C.check_state(0.0, (C.MAX_POSITION * 2, 0, 0), (1, 0, 0, 0), (0, 0, 0),
                         (0, 0, 0))[0] is None
    assert C.check_state(0.0, (0, 0, 0), (1, 0, 0, 0), (math.nan, 0, 0), (0, 0, 0))[0] is None
    assert C.check_state(0.0, (0, 0, 0), (2, 0, 0, 0), (0, 0, 0), (0, 0, 0))[0] is None
    assert C.check_thrust(-1.0, 33.9)[0] is None and C.check_thrust(17.0, 33.9) == (17.0, None)
    assert C.check_torque((0.0, 0.0, math.inf))[0] is None
    assert C.check_rotors((1.0, 2.0, 3.0))[0] is None
    assert C.omega_d((1.0, 2.0, 4.0, 8.0)) == 8.0 + 2.0 - 4.0 - 1.0


def test_state_message_puts_w_last_and_the_twist_in_the_body_frame():
    """docs/model.md §1: (x, y, z, w) on the message, linear twist = R^T v, angular = (p, q, r);
    the R here is scipy's, independent of quad_core.rotation."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from quad_core.rotation import euler_to_quat

    roll, pitch, yaw = 0.3, -0.2, 1.1
    q = euler_to_quat(roll, pitch, yaw)
    v, om = (1.0, -2.0, 0.5), (0.1, 0.2, -0.3)
    s = VehicleState(1.5, (1.0, 2.0, 3.0), v, q, om)
    msg = M.state_to_msg(s)
    assert (msg.header.frame_id, msg.child_frame_id) == (C.WORLD_FRAME, C.BODY_FRAME)
    o = msg.pose.pose.orientation
    assert (o.x, o.y, o.z, o.w) == (q[1], q[2], q[3], q[0])
    R = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    np.testing.assert_allclose(Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix(), R,
                               atol=1e-15)
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    np.testing.assert_allclose((lin.x, lin.y, lin.z), R.T @ np.array(v), atol=1e-15)
    assert (ang.x, ang.y, ang.z) == om
    back, why = M.state_from_msg(msg)
    assert why is None
    np.testing.assert_allclose(back.velocity, v, atol=1e-15)
    np.testing.assert_allclose(back.quat, q, atol=1e-15)
    assert back.omega == om

"""The flight table from serialized messages (what the recorder and the MCAP reader hand it)
against the values read off the rclpy message objects with an independent oracle (scipy's
rotations), row by row."""
from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState, TimeReference
from trajectory_msgs.msg import (MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint)
from geometry_msgs.msg import Transform, Twist

from quad_bringup.flight_table import FlightTable, TOPICS
from quad_bringup.metrics import COLUMNS

RNG = np.random.default_rng(11)
START = 5_000_000_000
PERIOD = 10_000_000


def stamp(msg, ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    return msg


def unit_quat():
    return Rotation.random(random_state=RNG).as_quat()      # x, y, z, w


def step_messages(ns):
    odom = stamp(Odometry(), ns)
    odom.header.frame_id, odom.child_frame_id = "world", "base_link"
    p, o = odom.pose.pose.position, odom.pose.pose.orientation
    p.x, p.y, p.z = RNG.uniform(-5, 5, 3)
    o.x, o.y, o.z, o.w = unit_quat()
    v, w = odom.twist.twist.linear, odom.twist.twist.angular
    v.x, v.y, v.z = RNG.uniform(-2, 2, 3)
    w.x, w.y, w.z = RNG.uniform(-1, 1, 3)

    ref = stamp(MultiDOFJointTrajectory(), ns)
    ref.header.frame_id, ref.joint_names = "world", ["base_link"]
    tf, vel, acc = Transform(), Twist(), Twist()
    tf.translation.x, tf.translation.y, tf.translation.z = RNG.uniform(-5, 5, 3)
    yaw = RNG.uniform(-3, 3)
    tf.rotation.z, tf.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    vel.linear.x, vel.linear.y, vel.linear.z = RNG.uniform(-2, 2, 3)
    ref.points = [MultiDOFJointTrajectoryPoint(transforms=[tf], velocities=[vel],
                                               accelerations=[acc])]

    sp = stamp(QuaternionStamped(), ns)
    sp.header.frame_id = "world"
    q = sp.quaternion
    q.x, q.y, q.z, q.w = Rotation.from_euler("ZYX", RNG.uniform(-0.5, 0.5, 3)).as_quat()

    thrust, torque = stamp(WrenchStamped(), ns), stamp(WrenchStamped(), ns)
    thrust.header.frame_id = torque.header.frame_id = "base_link"
    thrust.wrench.force.z = RNG.uniform(5, 15)
    t = torque.wrench.torque
    t.x, t.y, t.z = RNG.uniform(-0.1, 0.1, 3)

    rotors = stamp(JointState(), ns)
    rotors.header.frame_id, rotors.name = "base_link", ["m1", "m2", "m3", "m4"]
    rotors.velocity = list(RNG.uniform(300, 600, 4))

    tick = stamp(TimeReference(), ns)
    tick.time_ref.sec, tick.time_ref.nanosec = divmod(START, 1_000_000_000)
    tick.source = "episode 1"
    return {"state": odom, "reference": ref, "attitude_setpoint": sp, "thrust": thrust,
            "torque": torque, "rotor_speeds": rotors, "episode_time": tick}


def expected_row(ns, m):
    """The row from the message objects: world velocity R v_body, ZYX Euler angles."""
    o = m["state"].pose.pose.orientation
    R = Rotation.from_quat([o.x, o.y, o.z, o.w])
    psi, theta, phi = R.as_euler("ZYX")
    p, v, w = (m["state"].pose.pose.position, m["state"].twist.twist.linear,
               m["state"].twist.twist.angular)
    vw = R.apply([v.x, v.y, v.z])
    pt = m["reference"].points[0]
    tr, rq, rv = pt.transforms[0].translation, pt.transforms[0].rotation, pt.velocities[0]
    ref_yaw = Rotation.from_quat([rq.x, rq.y, rq.z, rq.w]).as_euler("ZYX")[0]
    q = m["attitude_setpoint"].quaternion
    sp_psi, sp_theta, sp_phi = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_euler("ZYX")
    tq = m["torque"].wrench.torque
    return [(ns - START) * 1e-9, p.x, p.y, p.z, *vw, phi, theta, psi, w.x, w.y, w.z,
            tr.x, tr.y, tr.z, rv.linear.x, rv.linear.y, rv.linear.z, ref_yaw,
            sp_phi, sp_theta, sp_psi, m["thrust"].wrench.force.z, tq.x, tq.y, tq.z,
            *m["rotor_speeds"].velocity]


def test_rows_hold_the_values_sent_on_every_topic():
    ft = FlightTable()
    want = []
    for k in range(25):
        ns = START + k * PERIOD
        msgs = step_messages(ns)
        for topic in reversed(TOPICS):             # arrival order does not matter
            if topic in msgs:
                assert ft.handler(topic)(serialize_message(msgs[topic])) is True
        want.append(expected_row(ns, msgs))
    got = ft.table()
    assert got.shape == (25, len(COLUMNS))
    np.testing.assert_allclose(got, np.array(want), rtol=0, atol=1e-12)


def test_a_step_without_its_reference_is_no_row_and_bad_bytes_are_refused():
    ft = FlightTable()
    msgs = step_messages(START)
    for topic in ("state", "episode_time", "thrust"):
        ft.handler(topic)(serialize_message(msgs[topic]))
    assert ft.table().shape == (0, len(COLUMNS))
    assert ft.missing(START, START, PERIOD).keys() == {"ref", "sp", "torque", "rotors"}
    for topic in ("state", "reference", "attitude_setpoint", "thrust", "rotor_speeds"):
        assert ft.handler(topic)(b"\x00\x01\x00\x00garbage") is False
    nan = msgs["thrust"]
    nan.wrench.force.z = math.nan
    assert ft.handler("thrust")(serialize_message(nan)) is False


def test_status_is_read_from_the_message_object():
    ft = FlightTable()
    st = DiagnosticStatus(message="finished", values=[KeyValue(key="steps", value="20001")])
    ft.handler("status")(st)
    assert ft.status == {"steps": "20001", "message": "finished"} and ft.status_seq == 1


def test_the_tables_topics_and_the_records_sets_are_derived_from_the_contract():
    from quad_bringup import bag
    from quad_bringup import flight_table as F
    from quad_core import contract as C
    assert set(TOPICS) == {"state", "ground_truth", "reference", "attitude_setpoint", "thrust",
                           "torque", "rotor_speeds", "episode_time"}
    assert F.KEY_TOPIC == {"state": "state", "truth": "ground_truth", "ref": "reference",
                           "sp": "attitude_setpoint", "thrust": "thrust", "torque": "torque",
                           "rotors": "rotor_speeds"}
    assert set(F.LOCKSTEP_KEYS) == set(F.KEYS) - {"truth"}      # ground_truth: not stepped
    assert all(callable(FlightTable().handler(t)) for t in TOPICS)
    graph = tuple(t for t in C.STEPPED if not C.BY_NAME[t].sensors)
    assert bag.LOCKSTEP_TOPICS == graph + ("status", "imu", "pose")   # with the estimator
    assert bag.GUARDED_TOPICS == graph + ("status", "ground_truth", "imu", "pose")


def test_the_estimation_errors_of_an_episode_are_state_minus_truth_from_5_s_on():
    from quad_bringup.flight_table import EstimationErrors
    ft = FlightTable()
    assert ft.estimation_errors(START) == {}
    offset = np.array([1e-3, -2e-3, 3e-3])
    first = EstimationErrors.AFTER_NS // PERIOD
    for k in range(first + 10):
        ns = START + k * PERIOD
        truth = step_messages(ns)["state"]
        state = stamp(Odometry(), ns)
        state.header.frame_id, state.child_frame_id = "world", "base_link"
        state.pose, state.twist = truth.pose, truth.twist
        ft.handler("ground_truth")(serialize_message(truth))
        p = state.pose.pose.position
        # before 5 s a larger error, which is not counted
        x, y, z = np.array([p.x, p.y, p.z]) + (offset if k >= first else 10 * offset)
        p.x, p.y, p.z = x, y, z
        ft.handler("state")(serialize_message(state))
    e = ft.estimation_errors(START)
    # positions within 5 m: the difference of two doubles is exact to eps * 5 m
    for axis, want in zip("xyz", np.abs(offset)):
        assert abs(e[f"estimation_max_abs_err_{axis}"] - want) <= 4 * 2.2e-16 * 5
        assert abs(e[f"estimation_rms_err_{axis}"] - want) <= 4 * 2.2e-16 * 5
    assert all(e[f"estimation_max_abs_err_{a}"] == 0.0
               for a in ("vx", "vy", "vz", "roll", "pitch", "yaw"))

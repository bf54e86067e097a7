"""Conversions between the stack's plain types and standard ROS 2 messages.

Topics (relative names, so a namespace such as /quad1 applies to all of them):

  state             nav_msgs/Odometry: pose in ``world`` (ENU), orientation as a quaternion
                    (geometry_msgs order x, y, z, w); twist in ``base_link`` (FLU) as ROS
                    defines it for Odometry: linear = body-frame velocity, angular = (p, q, r).
  rotor_speeds      sensor_msgs/JointState: velocity[i] = Omega_i (rad/s), rotors m1..m4.
  episode_time      sensor_msgs/TimeReference: header.stamp = sim time t, time_ref = the
                    time the current episode started; the trajectory runs on t - time_ref.
  reference         trajectory_msgs/MultiDOFJointTrajectory, one point: transform
                    translation = position (m), rotation = yaw quaternion; velocities[0]
                    linear = velocity (m/s), angular.z = yaw rate; accelerations[0] linear.
  attitude_setpoint geometry_msgs/QuaternionStamped: desired attitude (phi_d, theta_d, psi_d).
  thrust            geometry_msgs/WrenchStamped in base_link: force.z = U1 (N).
  torque            geometry_msgs/WrenchStamped in base_link: torque = (U2, U3, U4) (N m).

Every ``*_from_msg`` returns None for a message that must be refused (non-finite or absurd
values) together with the reason, so the node can count it and carry on.
"""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import QuaternionStamped, Transform, Twist, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_sim import wire
from quad_sim.rotation import euler_to_quat, quat_to_matrix
from quad_sim.types import AttitudeCommand, Reference, VehicleState

# Frames, sanity bounds (anything beyond is a broken message, not a state of this vehicle)
# and the checks are shared with quad_sim.wire, the same conversions on serialized bytes.
WORLD_FRAME, BODY_FRAME, ROTOR_NAMES = wire.WORLD_FRAME, wire.BODY_FRAME, wire.ROTOR_NAMES
MAX_POSITION, MAX_SPEED = wire.MAX_POSITION, wire.MAX_SPEED
MAX_RATE, MAX_ACCEL = wire.MAX_RATE, wire.MAX_ACCEL


def to_stamp(t: float) -> Time:
    """Seconds (sim time) to builtin_interfaces/Time, rounded to the nanosecond."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def from_stamp(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _finite_bounded(values, bound) -> bool:
    return all(math.isfinite(v) and abs(v) <= bound for v in values)


# -- state -----------------------------------------------------------------------------
def state_to_msg(s: VehicleState, msg: Odometry | None = None, stamp: Time | None = None
                 ) -> Odometry:
    """``stamp`` (exact, e.g. from :func:`ns_to_stamp`) overrides ``s.t`` rounded to ns; so
    for every ``*_to_msg`` below."""
    msg = msg or Odometry()
    msg.header.stamp = stamp or to_stamp(s.t)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = BODY_FRAME
    p = msg.pose.pose.position
    p.x, p.y, p.z = s.position
    o = msg.pose.pose.orientation
    o.w, o.x, o.y, o.z = s.quat
    # Odometry's twist is expressed in child_frame_id: v_body = R^T v_world.
    R = quat_to_matrix(*s.quat)
    vw = s.velocity
    lin = msg.twist.twist.linear
    lin.x = R[0][0] * vw[0] + R[1][0] * vw[1] + R[2][0] * vw[2]
    lin.y = R[0][1] * vw[0] + R[1][1] * vw[1] + R[2][1] * vw[2]
    lin.z = R[0][2] * vw[0] + R[1][2] * vw[1] + R[2][2] * vw[2]
    ang = msg.twist.twist.angular
    ang.x, ang.y, ang.z = s.omega
    return msg


def state_from_msg(msg: Odometry):
    """(VehicleState, None) or (None, reason)."""
    p = msg.pose.pose.position
    o = msg.pose.pose.orientation
    lin = msg.twist.twist.linear
    ang = msg.twist.twist.angular
    return wire.check_state(from_stamp(msg.header.stamp), (p.x, p.y, p.z),
                            (o.w, o.x, o.y, o.z), (lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z))


# -- rotors ----------------------------------------------------------------------------
def rotors_to_msg(t: float, omega, msg: JointState | None = None,
                  stamp: Time | None = None) -> JointState:
    msg = msg or JointState()
    msg.header.stamp = stamp or to_stamp(t)
    msg.header.frame_id = BODY_FRAME
    if not msg.name:
        msg.name = list(ROTOR_NAMES)
    msg.velocity = [float(w) for w in omega]
    return msg


def rotors_from_msg(msg: JointState):
    return wire.check_rotors(msg.velocity)


# -- reference -------------------------------------------------------------------------
def reference_to_msg(r: Reference, msg: MultiDOFJointTrajectory | None = None,
                     stamp: Time | None = None) -> MultiDOFJointTrajectory:
    msg = msg or MultiDOFJointTrajectory()
    msg.header.stamp = stamp or to_stamp(r.t)
    msg.header.frame_id = WORLD_FRAME
    if not msg.joint_names:
        msg.joint_names = [BODY_FRAME]
    pt = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x, tf.translation.y, tf.translation.z = r.position
    q = euler_to_quat(0.0, 0.0, r.yaw)
    tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z = q
    vel = Twist()
    vel.linear.x, vel.linear.y, vel.linear.z = r.velocity
    vel.angular.z = r.yaw_rate
    acc = Twist()
    acc.linear.x, acc.linear.y, acc.linear.z = r.acceleration
    pt.transforms = [tf]
    pt.velocities = [vel]
    pt.accelerations = [acc]
    msg.points = [pt]
    return msg


def reference_from_msg(msg: MultiDOFJointTrajectory):
    if len(msg.points) != 1:
        return None, f"reference: expected 1 point, got {len(msg.points)}"
    pt = msg.points[0]
    if len(pt.transforms) != 1 or len(pt.velocities) != 1 or len(pt.accelerations) != 1:
        return None, "reference: point needs one transform, velocity and acceleration"
    tr = pt.transforms[0].translation
    rq = pt.transforms[0].rotation
    v = pt.velocities[0]
    a = pt.accelerations[0]
    return wire.check_reference(from_stamp(msg.header.stamp), (tr.x, tr.y, tr.z),
                                (v.linear.x, v.linear.y, v.linear.z), v.angular.z,
                                (a.linear.x, a.linear.y, a.linear.z), (rq.w, rq.x, rq.y, rq.z))


# -- position-loop output --------------------------------------------------------------
def attitude_to_msg(c: AttitudeCommand, msg: QuaternionStamped | None = None,
                    stamp: Time | None = None) -> QuaternionStamped:
    msg = msg or QuaternionStamped()
    msg.header.stamp = stamp or to_stamp(c.t)
    msg.header.frame_id = WORLD_FRAME
    q = euler_to_quat(c.roll, c.pitch, c.yaw)
    msg.quaternion.w, msg.quaternion.x, msg.quaternion.y, msg.quaternion.z = q
    return msg


def attitude_from_msg(msg: QuaternionStamped):
    """((roll, pitch, yaw), None) or (None, reason)."""
    q = msg.quaternion
    return wire.check_attitude((q.w, q.x, q.y, q.z))


def wrench_to_msg(t: float, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0),
                  msg: WrenchStamped | None = None, stamp: Time | None = None) -> WrenchStamped:
    msg = msg or WrenchStamped()
    msg.header.stamp = stamp or to_stamp(t)
    msg.header.frame_id = BODY_FRAME
    f, tq = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = force
    tq.x, tq.y, tq.z = torque
    return msg


def thrust_from_msg(msg: WrenchStamped, max_thrust: float):
    return wire.check_thrust(msg.wrench.force.z, max_thrust)


def torque_from_msg(msg: WrenchStamped, bound: float = 1.0e3):
    t = msg.wrench.torque
    return wire.check_torque((t.x, t.y, t.z), bound)

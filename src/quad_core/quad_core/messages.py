"""rclpy messages of the stack's topics (quad_core.contract: types, frames, checks) from and
to the plain types of quad_core.types.

Every ``*_from_msg`` returns None for a message that must be refused (non-finite or absurd
values) together with the reason, so the node can count it and carry on. The lockstep path
sends and reads the same messages as serialized bytes (quad_core.wire).
"""
from __future__ import annotations

from collections import deque
import importlib

from builtin_interfaces.msg import Time
from geometry_msgs.msg import QuaternionStamped, Transform, Twist, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path

from quad_core import contract as C
from quad_core import wire
from quad_core.contract import BODY_FRAME, ROTOR_NAMES, WORLD_FRAME
from quad_core.rotation import euler_to_quat, quat_to_matrix
from quad_core.types import AttitudeCommand, Reference, VehicleState



def message_type(topic: str):
    """The rclpy message class of a topic of the contract (``"state"`` -> Odometry)."""
    pkg, _, name = C.BY_NAME[topic].type.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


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
    return C.check_state(from_stamp(msg.header.stamp), (p.x, p.y, p.z),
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
    return C.check_rotors(msg.velocity)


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
    return C.check_reference(from_stamp(msg.header.stamp), (tr.x, tr.y, tr.z),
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
    return C.check_attitude((q.w, q.x, q.y, q.z))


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
    if msg.header.frame_id != BODY_FRAME:
        return None, f"thrust: frame_id is not {BODY_FRAME}"
    return C.check_thrust(msg.wrench.force.z, max_thrust)


def torque_from_msg(msg: WrenchStamped, bound: float = 1.0e3):
    if msg.header.frame_id != BODY_FRAME:
        return None, f"torque: frame_id is not {BODY_FRAME}"
    t = msg.wrench.torque
    return C.check_torque((t.x, t.y, t.z), bound)


# -- visualisation (RViz / Foxglove) ---------------------------------------------------
MARKER_TYPES = {"line_list": Marker.LINE_LIST, "cylinder": Marker.CYLINDER,
                "sphere": Marker.SPHERE}


def pose_to_msg(position, quat, stamp: Time, frame: str = WORLD_FRAME) -> PoseStamped:
    """geometry_msgs/PoseStamped at ``position`` with ``quat`` (w, x, y, z)."""
    ps = PoseStamped()
    ps.header.stamp = stamp
    ps.header.frame_id = frame
    p = ps.pose.position
    p.x, p.y, p.z = (float(v) for v in position)
    o = ps.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in quat)
    return ps


def path_to_msg(poses, stamp: Time, msg: Path | None = None) -> Path:
    """nav_msgs/Path in ``world`` of PoseStamped ``poses`` (oldest first)."""
    msg = msg or Path()
    msg.header.stamp = stamp
    msg.header.frame_id = WORLD_FRAME
    msg.poses = list(poses)
    return msg


class PathBuffer:
    """The last ``maxlen`` poses, as a nav_msgs/Path ready to publish.

    rclpy converts a Path from Python at every publish, ~3 us per pose (1.6 ms for 500
    poses, in the plant's lockstep step). Here each pose is serialized once, when it is
    added (quad_core.wire.PathCodec), and :meth:`serialized` joins the Path header and the
    blocks. The first Path is checked against rclpy's own deserialisation and the plain
    message is published instead if it ever differed."""

    def __init__(self, maxlen: int, frame: str = WORLD_FRAME):
        self.frame = frame
        self._codec = wire.PathCodec(frame)
        self.fast = self._codec.fast
        self._checked = False
        self.poses: deque = deque(maxlen=maxlen)
        self.blocks: deque = deque(maxlen=maxlen)

    def resize(self, maxlen: int) -> None:
        if maxlen != self.poses.maxlen:
            self.poses = deque(self.poses, maxlen=maxlen)
            self.blocks = deque(self.blocks, maxlen=maxlen)

    def __len__(self) -> int:
        return len(self.poses)

    def append(self, position, quat, stamp: Time) -> None:
        ps = pose_to_msg(position, quat, stamp, self.frame)
        self.poses.append(ps)
        p, o = ps.pose.position, ps.pose.orientation
        self.blocks.append(self._codec.pose(stamp.sec, stamp.nanosec, (p.x, p.y, p.z),
                                            (o.x, o.y, o.z, o.w)))

    def message(self, stamp: Time) -> Path:
        msg = path_to_msg(self.poses, stamp)
        msg.header.frame_id = self.frame
        return msg

    def serialized(self, stamp: Time):
        """The Path's CDR bytes (or the message itself if the packed layout is not rclpy's)."""
        if not self.fast:
            return self.message(stamp)
        data = self._codec.path(stamp.sec, stamp.nanosec, self.blocks)
        if not self._checked and self.blocks:
            self._checked = True
            msg = self.message(stamp)
            self.fast = reads_as(data, msg)
            if not self.fast:
                return msg
        return data


def reads_as(data: bytes, msg) -> bool:
    """Whether the CDR ``data`` reads back as ``msg`` does once rclpy serialised it (the
    check of the stack's own encoders before their first use: compared as messages, since
    rclpy leaves its padding bytes unwritten and rounds float32 fields)."""
    from rclpy.serialization import deserialize_message, serialize_message
    t = type(msg)
    return deserialize_message(data, t) == deserialize_message(serialize_message(msg), t)


class MarkerWriter:
    """``markers`` as CDR bytes ready to publish (quad_core.wire.MarkersCodec).

    rclpy converts a MarkerArray from Python at every publish, ~0.3 ms for the vehicle's
    six markers (each nests a CompressedImage, a MeshFile...); the codec packs the stamps
    and poses into a layout made once. Each new layout is checked against rclpy's own
    serialisation of the same array (:func:`reads_as`), and the message itself is
    published instead if they ever differed."""

    def __init__(self, frame: str = WORLD_FRAME):
        self._codec = wire.MarkersCodec(MARKER_TYPES, frame)
        self.fast = True
        self._msg = None

    def serialized(self, specs, stamp: Time):
        if self.fast:
            data, new = self._codec.encode(specs, stamp.sec, stamp.nanosec)
            if not new:
                return data
            self._msg = markers_to_msg(specs, stamp)
            self.fast = reads_as(data, self._msg)
            if self.fast:
                return data
        self._msg = markers_to_msg(specs, stamp, self._msg)
        return self._msg


def markers_to_msg(specs, stamp: Time, msg: MarkerArray | None = None) -> MarkerArray:
    """visualization_msgs/MarkerArray in ``world`` of quad_sim.viz.MarkerSpec ``specs``.

    Given the previous array ``msg`` of the same markers, it is updated in place: building
    a Marker from Python costs ~40 us (it nests a CompressedImage, a MeshFile...)."""
    if msg is None or [(m.ns, m.id) for m in msg.markers] != [(s.ns, s.id) for s in specs]:
        msg = MarkerArray()
        msg.markers = [Marker() for _ in specs]
    for m, s in zip(msg.markers, specs):
        m.header.stamp = stamp
        m.header.frame_id = WORLD_FRAME
        m.ns, m.id, m.type, m.action = s.ns, s.id, MARKER_TYPES[s.kind], Marker.ADD
        p, o = m.pose.position, m.pose.orientation
        p.x, p.y, p.z = s.position
        o.w, o.x, o.y, o.z = s.orientation
        m.scale.x, m.scale.y, m.scale.z = s.scale
        m.color.r, m.color.g, m.color.b, m.color.a = s.color
        if len(m.points) != len(s.points) or any(
                (q.x, q.y, q.z) != v for q, v in zip(m.points, s.points)):
            m.points = [Point(x=x, y=y, z=z) for x, y, z in s.points]
    return msg


# -- sensors (imu, pose) and the estimate ----------------------------------------------
def imu_to_msg(t_ns: int, gyro, accel, gyro_var: float, accel_var: float):
    """sensor_msgs/Imu in base_link: no orientation (orientation_covariance[0] = -1, REP-145),
    angular_velocity = gyro (rad/s), linear_acceleration = specific force (m/s^2)."""
    from sensor_msgs.msg import Imu
    msg = Imu()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = BODY_FRAME
    msg.orientation_covariance[0] = -1.0
    a, f = msg.angular_velocity, msg.linear_acceleration
    a.x, a.y, a.z = gyro
    f.x, f.y, f.z = accel
    for i in (0, 4, 8):
        msg.angular_velocity_covariance[i] = gyro_var
        msg.linear_acceleration_covariance[i] = accel_var
    return msg


def imu_from_msg(msg):
    """(stamp_ns, (gyro, accel)): the values as they are (the filter gates bad ones)."""
    a, f = msg.angular_velocity, msg.linear_acceleration
    return stamp_ns(msg.header.stamp), ((a.x, a.y, a.z), (f.x, f.y, f.z))


def pose_to_cov_msg(t_ns: int, position, quat, pos_var: float, att_var: float):
    """geometry_msgs/PoseWithCovarianceStamped in world, stamped with the acquisition time;
    covariance (x, y, z, rot x, rot y, rot z) diagonal."""
    from geometry_msgs.msg import PoseWithCovarianceStamped
    msg = PoseWithCovarianceStamped()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = WORLD_FRAME
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z = position
    o.w, o.x, o.y, o.z = quat
    for i in range(6):
        msg.pose.covariance[7 * i] = pos_var if i < 3 else att_var
    return msg


def pose_from_msg(msg):
    """(stamp_ns, (position, quat (w, x, y, z))), the values as they are."""
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    return stamp_ns(msg.header.stamp), ((p.x, p.y, p.z), (o.w, o.x, o.y, o.z))


def estimate_to_msg(t_ns: int, s: VehicleState, pose_cov, twist_cov) -> Odometry:
    """The state with its covariance: pose_cov 6x6 (position, rotation about world x, y, z),
    twist_cov 6x6 (body velocity, body rates), both row-major nested sequences."""
    msg = state_to_msg(s, stamp=ns_to_stamp(t_ns))
    msg.pose.covariance = [float(v) for row in pose_cov for v in row]
    msg.twist.covariance = [float(v) for row in twist_cov for v in row]
    return msg

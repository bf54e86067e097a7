"""The lockstep topics as serialized CDR bytes, straight from and to the stack's plain types.

The messages of :mod:`quad_core.contract` (standard types, frames, stamps), as
:mod:`quad_core.messages` builds them with rclpy; only the Python side is cheaper. rclpy turns every received
message into a tree of Python objects (a nav_msgs/Odometry is ~20 of them with two numpy
arrays: ~90 us) and builds one from every published message; a node that subscribes with
``raw=True`` and publishes ``bytes`` skips that, and these functions read and write the
few fields the stack uses with ``struct`` (a few us). Measured ping-pong between two
processes (Odometry out, WrenchStamped back): 280 -> 84 us per round trip.

CDR as ROS 2 / Fast DDS lays it out: a 4-byte encapsulation header (00 01 00 00: CDR,
little endian; 00 00 is big endian and is read too), then the fields in order, each
primitive aligned to its size counted from the end of the header; a string is a uint32
length (with its NUL) and the bytes; a sequence a uint32 count and the elements (a
sequence of float64 aligns to 8 after its count even when empty, as Fast CDR writes it,
though an empty one that ends the message may stop at its count).
Padding is written as zeros; a reader never looks at it.

Every ``decode_*`` returns ``(stamp_ns, value, None)`` or ``(stamp_ns, None, reason)``
(``stamp_ns`` is None if the bytes are not even a message); the checks are
quad_core.contract's, the ones ``messages.*_from_msg`` apply too.
This module imports no ROS (tested against rclpy's own serialization).
"""
from __future__ import annotations

import struct

from quad_core.contract import (BODY_FRAME, ROTOR_NAMES, WORLD_FRAME, check_attitude,
                                check_reference, check_rotors, check_state, check_thrust,
                                check_torque)
from quad_core.rotation import euler_to_quat, quat_to_matrix
from quad_core.types import Reference, VehicleState

CDR_LE = b"\x00\x01\x00\x00"
_NS = 1_000_000_000


# -- writing ---------------------------------------------------------------------------
class _Writer:
    """Lays a message out once; records where the values go, for a template."""

    def __init__(self):
        self.b = bytearray(CDR_LE)

    def align(self, n: int) -> None:
        self.b += bytes((-(len(self.b) - 4)) % n)

    def u32(self, v: int = 0) -> int:
        self.align(4)
        at = len(self.b)
        self.b += struct.pack("<I", v)
        return at

    def stamp(self) -> int:
        at = self.u32()
        self.u32()
        return at

    def string(self, s: str) -> None:
        data = s.encode() + b"\0"
        self.u32(len(data))
        self.b += data

    def f64(self, n: int) -> int:
        self.align(8)
        at = len(self.b)
        self.b += bytes(8 * n)
        return at

    def f64_seq(self, n: int) -> int:
        self.u32(n)
        return self.f64(n)


_STAMP = struct.Struct("<iI")
_D3 = struct.Struct("<3d")
_D4 = struct.Struct("<4d")
_D6 = struct.Struct("<6d")
_D7 = struct.Struct("<7d")


def _split(ns: int) -> tuple:
    return ns // _NS, ns % _NS


def _header(w: _Writer, frame: str) -> int:
    at = w.stamp()
    w.string(frame)
    return at


# nav_msgs/Odometry in world / base_link, covariances zero.
_w = _Writer()
_ODOM_STAMP = _header(_w, WORLD_FRAME)
_w.string(BODY_FRAME)
_ODOM_POSE = _w.f64(7)                      # position, orientation (x, y, z, w)
_w.f64(36)
_ODOM_TWIST = _w.f64(6)                     # linear, angular (body frame)
_w.f64(36)
_ODOM = bytes(_w.b)


def encode_state(stamp_ns: int, s: VehicleState) -> bytes:
    """nav_msgs/Odometry of ``s`` as :func:`messages.state_to_msg` fills it."""
    buf = bytearray(_ODOM)
    _STAMP.pack_into(buf, _ODOM_STAMP, *_split(stamp_ns))
    qw, qx, qy, qz = s.quat
    px, py, pz = s.position
    _D7.pack_into(buf, _ODOM_POSE, px, py, pz, qx, qy, qz, qw)
    # Odometry's twist is expressed in child_frame_id: v_body = R^T v_world.
    R = quat_to_matrix(*s.quat)
    vw = s.velocity
    wx, wy, wz = s.omega
    _D6.pack_into(buf, _ODOM_TWIST,
                  R[0][0] * vw[0] + R[1][0] * vw[1] + R[2][0] * vw[2],
                  R[0][1] * vw[0] + R[1][1] * vw[1] + R[2][1] * vw[2],
                  R[0][2] * vw[0] + R[1][2] * vw[1] + R[2][2] * vw[2], wx, wy, wz)
    return bytes(buf)


# sensor_msgs/JointState: name m1..m4, no position, velocity = Omega_i, effort = thrust_i.
_w = _Writer()
_ROT_STAMP = _header(_w, BODY_FRAME)
_w.u32(len(ROTOR_NAMES))
for _n in ROTOR_NAMES:
    _w.string(_n)
_w.f64_seq(0)
_ROT_VEL = _w.f64_seq(4)
_ROT_EFF = _w.f64_seq(4)
_ROTORS = bytes(_w.b)


def encode_rotors(stamp_ns: int, omega, effort) -> bytes:
    buf = bytearray(_ROTORS)
    _STAMP.pack_into(buf, _ROT_STAMP, *_split(stamp_ns))
    _D4.pack_into(buf, _ROT_VEL, *omega)
    _D4.pack_into(buf, _ROT_EFF, *effort)
    return bytes(buf)


# trajectory_msgs/MultiDOFJointTrajectory: one joint (base_link), one point.
_w = _Writer()
_REF_STAMP = _header(_w, WORLD_FRAME)
_w.u32(1)
_w.string(BODY_FRAME)
_w.u32(1)                                   # points
_w.u32(1)                                   # transforms
_REF_TF = _w.f64(7)                         # translation, rotation (x, y, z, w)
_w.u32(1)                                   # velocities
_REF_VEL = _w.f64(6)
_w.u32(1)                                   # accelerations
_REF_ACC = _w.f64(6)
_w.stamp()                                  # time_from_start = 0
_REFERENCE = bytes(_w.b)


def encode_reference(sec: int, nanosec: int, r: Reference) -> bytes:
    """As :func:`messages.reference_to_msg`; stamped (sec, nanosec) exactly."""
    buf = bytearray(_REFERENCE)
    _STAMP.pack_into(buf, _REF_STAMP, sec, nanosec)
    qw, qx, qy, qz = euler_to_quat(0.0, 0.0, r.yaw)
    _D7.pack_into(buf, _REF_TF, *r.position, qx, qy, qz, qw)
    _D6.pack_into(buf, _REF_VEL, *r.velocity, 0.0, 0.0, r.yaw_rate)
    _D6.pack_into(buf, _REF_ACC, *r.acceleration, 0.0, 0.0, 0.0)
    return bytes(buf)


# geometry_msgs/QuaternionStamped in world.
_w = _Writer()
_ATT_STAMP = _header(_w, WORLD_FRAME)
_ATT_Q = _w.f64(4)
_ATTITUDE = bytes(_w.b)


def encode_attitude(stamp_ns: int, roll: float, pitch: float, yaw: float) -> bytes:
    buf = bytearray(_ATTITUDE)
    _STAMP.pack_into(buf, _ATT_STAMP, *_split(stamp_ns))
    qw, qx, qy, qz = euler_to_quat(roll, pitch, yaw)
    _D4.pack_into(buf, _ATT_Q, qx, qy, qz, qw)
    return bytes(buf)


# geometry_msgs/WrenchStamped in base_link.
_w = _Writer()
_WR_STAMP = _header(_w, BODY_FRAME)
_WR_VALS = _w.f64(6)                        # force, torque
_WRENCH = bytes(_w.b)


def encode_wrench(stamp_ns: int, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0)) -> bytes:
    buf = bytearray(_WRENCH)
    _STAMP.pack_into(buf, _WR_STAMP, *_split(stamp_ns))
    _D6.pack_into(buf, _WR_VALS, *force, *torque)
    return bytes(buf)


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    return CDR_LE + _STAMP.pack(*_split(stamp_ns))


_TIME_REFS: dict = {}


def encode_time_reference(stamp_ns: int, time_ref_ns: int, source: str,
                          frame_id: str = "") -> bytes:
    """sensor_msgs/TimeReference (its layout kept per source and frame id)."""
    layout = _TIME_REFS.get((source, frame_id))
    if layout is None:
        if len(_TIME_REFS) > 64:
            _TIME_REFS.clear()
        w = _Writer()
        at = w.stamp()
        w.string(frame_id)
        at_ref = w.stamp()
        w.string(source)
        layout = _TIME_REFS[(source, frame_id)] = (bytes(w.b), at, at_ref)
    template, at, at_ref = layout
    buf = bytearray(template)
    _STAMP.pack_into(buf, at, *_split(stamp_ns))
    _STAMP.pack_into(buf, at_ref, *_split(time_ref_ns))
    return bytes(buf)


class PathCodec:
    """nav_msgs/Path of PoseStamped poses, all in ``frame``: each pose serialized once into
    its block (stamp, frame string, padding to 8, seven float64), the Path being its header
    (stamp, frame string), the pose count and the blocks. Every block has the same layout
    when the blocks start 8-aligned (``fast``; true for ``world``)."""

    def __init__(self, frame: str = WORLD_FRAME):
        f = frame.encode() + b"\0"
        n = len(f)
        self._f = f
        self._head = struct.Struct(f"<iII{n}s{(-(12 + n)) % 4}xI")
        self._block = struct.Struct(f"<iII{n}s{(-(self._head.size + 12 + n)) % 8}x7d")
        self.fast = self._head.size % 8 == 0 and self._block.size % 8 == 0

    def pose(self, sec: int, nanosec: int, position, quat_xyzw) -> bytes:
        return self._block.pack(sec, nanosec, len(self._f), self._f, *position, *quat_xyzw)

    def path(self, sec: int, nanosec: int, blocks) -> bytes:
        return b"".join((CDR_LE, self._head.pack(sec, nanosec, len(self._f), self._f,
                                                 len(blocks)), *blocks))


class MarkersCodec:
    """visualization_msgs/MarkerArray of marker specs (quad_sim.viz.MarkerSpec: ns, id,
    kind, position, orientation (w, x, y, z), scale, color, points), all in ``frame``,
    every other field empty or zero (action ADD, no lifetime, no texture, mesh or text).
    ``types``: kind -> the Marker type constant. A layout is made for the specs' fixed
    fields (everything but the stamp and the poses) and remade when they change, so
    drawing the same vehicle again only packs its stamps and poses."""

    def __init__(self, types: dict, frame: str = WORLD_FRAME):
        self.types = types
        self.frame = frame
        self.key = None
        self._template = b""
        self._at = ()

    def _layout(self, specs) -> bool:
        """Lay the array of ``specs`` out unless it is the current layout; whether it was
        made anew."""
        key = tuple((s.ns, s.id, s.kind, s.scale, s.color, s.points) for s in specs)
        if key == self.key:
            return False
        w = _Writer()
        w.u32(len(specs))
        at = []
        for s in specs:
            stamp = _header(w, self.frame)
            w.string(s.ns)
            w.align(4)
            w.b += struct.pack("<3i", s.id, self.types[s.kind], 0)     # id, type, ADD
            pose = w.f64(7)                          # position, orientation (x, y, z, w)
            w.b += _D3.pack(*s.scale)
            w.b += struct.pack("<4f", *s.color)
            w.stamp()                                # lifetime 0: for ever
            w.b += b"\0"                             # frame_locked
            w.u32(len(s.points))
            if s.points:
                w.f64(0)
                for p in s.points:
                    w.b += _D3.pack(*p)
            w.u32(0)                                 # colors
            w.string("")                             # texture_resource
            _header(w, "")                           # texture: header, format, data
            w.string("")
            w.u32(0)
            w.u32(0)                                 # uv_coordinates
            w.string("")                             # text
            w.string("")                             # mesh_resource
            w.string("")                             # mesh_file: filename, data
            w.u32(0)
            w.b += b"\0"                             # mesh_use_embedded_materials
            at.append((stamp, pose))
        self.key, self._template, self._at = key, bytes(w.b), tuple(at)
        return True

    def encode(self, specs, sec: int, nanosec: int) -> tuple:
        """(the CDR bytes of ``specs`` stamped (sec, nanosec), whether their layout is new:
        the first array, or fixed fields that changed)."""
        new = self._layout(specs)
        buf = bytearray(self._template)
        for (stamp, pose), s in zip(self._at, specs):
            _STAMP.pack_into(buf, stamp, sec, nanosec)
            ow, ox, oy, oz = s.orientation
            _D7.pack_into(buf, pose, *s.position, ox, oy, oz, ow)
        return bytes(buf), new


# -- reading ---------------------------------------------------------------------------
class Malformed(Exception):
    """Bytes that are not a message of the expected type."""


class _Codec:
    """The unpackers of one byte order."""

    def __init__(self, order: str):
        self.order = order
        self.u32 = struct.Struct(order + "I").unpack_from
        self.stamp = struct.Struct(order + "iI").unpack_from
        self.d4 = struct.Struct(order + "4d").unpack_from
        self.d6 = struct.Struct(order + "6d").unpack_from
        self.d7 = struct.Struct(order + "7d").unpack_from


_LE, _BE = _Codec("<"), _Codec(">")


def _codec(b) -> _Codec:
    h = b[0:4]
    if h == CDR_LE:
        return _LE
    if h == b"\x00\x00\x00\x00":
        return _BE
    raise Malformed("not CDR")


# Offsets below are absolute; the payload starts at 4, a multiple of 4, so 4-alignment is
# the same counted either way and 8-alignment (from the payload) is o = 4 mod 8.
def _a8(o: int) -> int:
    return o + ((4 - o) & 7)


def _after_string(c: _Codec, b, o: int) -> int:
    o += -o & 3
    n, = c.u32(b, o)
    o += 4 + n
    if n < 1 or o > len(b):
        raise Malformed("bad string")
    return o


def seconds(ns: int) -> float:
    """A stamp's ns as s, as a message's header is read (sec + nanosec 1e-9)."""
    return ns // _NS + (ns % _NS) * 1e-9


def _after_header(c: _Codec, b) -> tuple:
    """(stamp ns, stamp s as messages.from_stamp computes it, offset after the header)."""
    sec, nanosec = c.stamp(b, 4)
    return sec * _NS + nanosec, sec + nanosec * 1e-9, _after_string(c, b, 12)


def _count(c: _Codec, b, o: int) -> tuple:
    o += -o & 3
    n, = c.u32(b, o)
    return n, o + 4


def _after_f64_seq(c: _Codec, b, o: int) -> tuple:
    """(count, offset of the first element, offset after the sequence). An empty sequence
    at the very end may come without its alignment padding (a DDS payload stops at its
    last byte written), so only elements are checked against the length."""
    n, o = _count(c, b, o)
    o = _a8(o)
    end = o + 8 * n
    if n and end > len(b):
        raise Malformed("short")
    return n, o, end


_ERRORS = (Malformed, struct.error)


def decode_state(b):
    """nav_msgs/Odometry -> (stamp_ns, VehicleState | None, reason | None)."""
    try:
        c = _codec(b)
        stamp, t, o = _after_header(c, b)
        o = _a8(_after_string(c, b, o))                 # after child_frame_id
        px, py, pz, qx, qy, qz, qw = c.d7(b, o)
        vx, vy, vz, wx, wy, wz = c.d6(b, o + 344)        # after the pose's covariance
        if o + 680 > len(b):                             # and the twist's
            raise Malformed("short")
    except _ERRORS:
        return None, None, "state: malformed message"
    return (stamp, *check_state(t, (px, py, pz), (qw, qx, qy, qz), (vx, vy, vz),
                                (wx, wy, wz)))


def decode_rotors(b):
    """sensor_msgs/JointState -> (stamp_ns, (Omega_1..4) | None, reason | None)."""
    try:
        c = _codec(b)
        stamp, _, o = _after_header(c, b)
        n, o = _count(c, b, o)
        for _ in range(n):                               # names
            o = _after_string(c, b, o)
        o = _after_f64_seq(c, b, o)[2]                   # position
        n, at, o = _after_f64_seq(c, b, o)               # velocity
        _after_f64_seq(c, b, o)                          # effort
        vel = c.d4(b, at) if n == 4 else (0.0,) * n
    except _ERRORS:
        return None, None, "rotor_speeds: malformed message"
    return (stamp, *check_rotors(vel))


def decode_reference(b):
    """trajectory_msgs/MultiDOFJointTrajectory -> (stamp_ns, Reference | None, reason)."""
    one = "reference: point needs one transform, velocity and acceleration"
    try:
        c = _codec(b)
        stamp, t, o = _after_header(c, b)
        n, o = _count(c, b, o)
        for _ in range(n):                               # joint_names
            o = _after_string(c, b, o)
        n, o = _count(c, b, o)
        if n != 1:
            return stamp, None, f"reference: expected 1 point, got {n}"
        n, o = _count(c, b, o)
        if n != 1:
            return stamp, None, one
        o = _a8(o)
        tx, ty, tz, qx, qy, qz, qw = c.d7(b, o)
        n, o = _count(c, b, o + 56)
        if n != 1:
            return stamp, None, one
        o = _a8(o)
        vel = c.d6(b, o)
        n, o = _count(c, b, o + 48)
        if n != 1:
            return stamp, None, one
        o = _a8(o)
        acc = c.d6(b, o)
        c.stamp(b, o + 48)                               # time_from_start
    except _ERRORS:
        return None, None, "reference: malformed message"
    return (stamp, *check_reference(t, (tx, ty, tz), vel[0:3], vel[5], acc[0:3],
                                    (qw, qx, qy, qz)))


def decode_attitude(b):
    """geometry_msgs/QuaternionStamped -> (stamp_ns, (roll, pitch, yaw) | None, reason)."""
    got = read_quaternion(b)
    if got is None:
        return None, None, "attitude_setpoint: malformed message"
    return (got[0], *check_attitude(got[1]))


def _wrench(b):
    c = _codec(b)
    stamp, _, o = _after_header(c, b)
    return stamp, c.d6(b, _a8(o))


# A command's header as the controllers write it: frame_id base_link (length with its NUL).
_BODY_FRAME_CDR = struct.pack("<I", len(BODY_FRAME) + 1) + BODY_FRAME.encode() + b"\0"
_BODY_FRAME_CDR_BE = struct.pack(">I", len(BODY_FRAME) + 1) + BODY_FRAME.encode() + b"\0"


def _body_frame(b) -> bool:
    """The header's frame_id is base_link (a command in any other frame is refused)."""
    want = _BODY_FRAME_CDR if b[1:2] == b"\x01" else _BODY_FRAME_CDR_BE
    return b[12:12 + len(want)] == want


def decode_thrust(b, max_thrust: float):
    """WrenchStamped on ``thrust`` (frame base_link) -> (stamp_ns, U1 | None, reason)."""
    try:
        stamp, v = _wrench(b)
    except _ERRORS:
        return None, None, "thrust: malformed message"
    if not _body_frame(b):
        return stamp, None, f"thrust: frame_id is not {BODY_FRAME}"
    return (stamp, *check_thrust(v[2], max_thrust))


def decode_torque(b):
    """WrenchStamped on ``torque`` (frame base_link) -> (stamp_ns, (U2, U3, U4) | None,
    reason)."""
    try:
        stamp, v = _wrench(b)
    except _ERRORS:
        return None, None, "torque: malformed message"
    if not _body_frame(b):
        return stamp, None, f"torque: frame_id is not {BODY_FRAME}"
    return (stamp, *check_torque(v[3:6]))


def decode_time_reference(b):
    """sensor_msgs/TimeReference -> (stamp_ns, ((sec, nanosec), time_ref_ns) | None, why)."""
    try:
        c = _codec(b)
        sec, nanosec = c.stamp(b, 4)
        o = _after_string(c, b, 12)
        o += -o & 3
        ref_sec, ref_nanosec = c.stamp(b, o)
        _after_string(c, b, o + 8)                      # source
    except _ERRORS:
        return None, None, "episode_time: malformed message"
    return sec * _NS + nanosec, ((sec, nanosec), ref_sec * _NS + ref_nanosec), None


# -- raw field readers (no value checks), for recorders ----------------------------------
def read_quaternion(b):
    """QuaternionStamped -> (stamp_ns, (w, x, y, z)) as sent; None if not a message."""
    try:
        c = _codec(b)
        stamp, _, o = _after_header(c, b)
        qx, qy, qz, qw = c.d4(b, _a8(o))
    except _ERRORS:
        return None
    return stamp, (qw, qx, qy, qz)


def read_wrench(b):
    """WrenchStamped -> (stamp_ns, (fx, fy, fz, tx, ty, tz)) as sent; None if not one."""
    try:
        return _wrench(b)
    except _ERRORS:
        return None


def read_joint_velocities(b):
    """JointState -> (stamp_ns, velocity tuple) as sent; None if not a message."""
    try:
        c = _codec(b)
        stamp, _, o = _after_header(c, b)
        n, o = _count(c, b, o)
        for _ in range(n):
            o = _after_string(c, b, o)
        o = _after_f64_seq(c, b, o)[2]
        n, at, _ = _after_f64_seq(c, b, o)
        return stamp, struct.unpack_from(f"{c.order}{n}d", b, at)
    except _ERRORS:
        return None

"""quad_sim.viz: the vehicle's markers sit where the mixer puts the rotors."""
import math

import numpy as np
import pytest

from scipy.spatial.transform import Rotation


def rot_zyx(phi, theta, psi):
    """Independent oracle (scipy): R = Rz(psi) Ry(theta) Rx(phi)."""
    return Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
from quad_sim.mixer import SPIN, Mixer
from quad_core.rotation import euler_to_quat
from quad_sim.vehicle import PAPER
from quad_sim.viz import ROTOR_COLORS, rotor_positions, vehicle_markers


def mixer_arms(frame):
    """Rotor (x, y) recovered from the mixer's matrix: row 2 is b y_i, row 3 is -b x_i."""
    m = Mixer.from_params(PAPER.with_(frame=frame)).matrix
    b = PAPER.thrust_factor
    return np.column_stack((-m[2] / b, m[1] / b))


@pytest.mark.parametrize("frame", ["plus", "x"])
def test_rotor_positions_match_the_mixer_arm_geometry(frame):
    r = np.array(rotor_positions(PAPER.arm_length, frame))
    np.testing.assert_allclose(r[:, :2], mixer_arms(frame), rtol=1e-12, atol=1e-15)
    assert np.all(r[:, 2] == 0.0)
    np.testing.assert_allclose(np.hypot(r[:, 0], r[:, 1]), PAPER.arm_length, rtol=1e-12)


def test_plus_frame_is_m1_front_m2_right_m3_back_m4_left_and_x_turns_45_degrees():
    l = PAPER.arm_length
    assert rotor_positions(l, "plus") == ((l, 0.0, 0.0), (0.0, -l, 0.0), (-l, 0.0, 0.0),
                                          (0.0, l, 0.0))
    for (x, y, _), a in zip(rotor_positions(l, "x"), (45.0, -45.0, 225.0, 135.0)):
        assert math.isclose(math.degrees(math.atan2(y, x)) % 360.0, a % 360.0)
    with pytest.raises(ValueError):
        rotor_positions(l, "h")


@pytest.mark.parametrize("frame", ["plus", "x"])
def test_markers_follow_the_vehicle_pose(frame):
    pos, euler = (1.0, -2.0, 3.0), (0.3, -0.2, 1.1)
    quat = euler_to_quat(*euler)
    specs = vehicle_markers(pos, quat, PAPER.arm_length, frame, reference=(1.5, -2.0, 3.2))
    arms, rotors, ref = specs[0], specs[1:5], specs[5]
    assert len(specs) == 6
    assert arms.kind == "line_list" and arms.position == pos and arms.orientation == quat
    body = rotor_positions(PAPER.arm_length, frame)
    assert arms.points == tuple(p for r in body for p in ((0.0, 0.0, 0.0), r))
    R = rot_zyx(*euler)
    for i, (m, r) in enumerate(zip(rotors, body)):
        assert m.kind == "cylinder" and m.id == i + 1 and m.orientation == quat
        np.testing.assert_allclose(m.position, np.array(pos) + R @ np.array(r), atol=1e-12)
        assert m.scale[0] == m.scale[1] < math.sqrt(2.0) * PAPER.arm_length   # no overlap
        assert m.color == ROTOR_COLORS[SPIN[i]]
    assert ref.kind == "sphere" and ref.ns == "reference" and ref.position == (1.5, -2.0, 3.2)
    assert len({(s.ns, s.id) for s in specs}) == len(specs)     # RViz replaces by (ns, id)


def test_no_reference_no_reference_marker():
    specs = vehicle_markers((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 0.2)
    assert [s.ns for s in specs] == ["vehicle"] * 5


def _random_pose(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return tuple(float(v) for v in rng.uniform(-5, 5, 3)), tuple(float(v) for v in q)


@pytest.mark.parametrize("frame", ["plus", "x"])
def test_the_markers_bytes_read_back_as_rclpys_own_serialisation_of_the_array(frame):
    """MarkerWriter's CDR (quad_core.wire.MarkersCodec) is the MarkerArray rclpy would
    have sent: both read back equal (rclpy leaves its padding unwritten, so bytes are
    compared as messages), for both frames, with and without the reference, over stamps
    and poses, across layout changes; its own padding is zeros."""
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray
    from quad_core import messages as M
    from quad_core.wire import MarkersCodec
    rng = np.random.default_rng(7)
    writer = M.MarkerWriter()
    for i, ns in enumerate([0, 100_000_000, 1_234_567_890_123, 2**31 * 10**9 - 1] * 3):
        pos, quat = _random_pose(rng)
        ref = None if i % 3 == 1 else tuple(float(v) for v in rng.uniform(-5, 5, 3))
        specs = vehicle_markers(pos, quat, PAPER.arm_length * (1 + i // 4), frame, ref)
        stamp = M.ns_to_stamp(ns)
        data = writer.serialized(specs, stamp)
        assert isinstance(data, bytes) and writer.fast
        expected = serialize_message(M.markers_to_msg(specs, stamp))
        assert len(data) == len(expected)
        assert deserialize_message(data, MarkerArray) == \
            deserialize_message(expected, MarkerArray)
    codec = MarkersCodec(M.MARKER_TYPES)
    specs = vehicle_markers((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), 0.2, frame, (0, 0, 1))
    (data, new), (again, new_again) = codec.encode(specs, 1, 2), codec.encode(specs, 1, 2)
    assert new and not new_again and again == data
    padding = data[4 + 4 + 8 + 4 + 6:4 + 4 + 8 + 4 + 8]
    assert padding == b"\0\0"                   # after the first marker's "world\0"


def test_a_layout_that_differs_from_rclpys_falls_back_to_the_message():
    from visualization_msgs.msg import MarkerArray
    from quad_core import messages as M
    writer = M.MarkerWriter()
    writer._codec.types = {**M.MARKER_TYPES, "sphere": 1}      # a wrong type constant
    specs = vehicle_markers((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), 0.2, "plus", (0, 0, 1))
    for _ in range(2):
        out = writer.serialized(specs, M.ns_to_stamp(10))
        assert isinstance(out, MarkerArray) and not writer.fast
        assert [m.type for m in out.markers][-1] == M.MARKER_TYPES["sphere"]

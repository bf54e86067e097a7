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

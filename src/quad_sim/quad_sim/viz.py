"""Geometry of the RViz/Foxglove view of the vehicle, without ROS.

The plant publishes ``markers`` (visualization_msgs/MarkerArray, frame ``world``) built from
these specs by quad_core.messages: the arms as one LINE_LIST from the centre of mass to each
rotor, each rotor as a flat CYLINDER (disc) at its place on the frame, and the reference
point as a SPHERE. Rotor places come from the vehicle parameters and the mixer's layout
(quad_sim.mixer: M1 at +x, M2 at -y, M3 at -x, M4 at +y for the plus frame, every rotor
turned by +45 degrees for the X frame), so the picture is the frame the dynamics fly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quad_sim.mixer import PLUS_ANGLES, SPIN
from quad_core.rotation import quat_to_matrix

ARM_WIDTH = 0.02            # m, line width of the arms
ROTOR_RADIUS = 0.45         # x arm length: discs of neighbouring rotors never overlap
ROTOR_THICKNESS = 0.01      # m
REFERENCE_DIAMETER = 0.08   # m
ARM_COLOR = (0.25, 0.25, 0.25, 1.0)
ROTOR_COLORS = {1.0: (0.1, 0.45, 0.9, 0.8), -1.0: (0.9, 0.4, 0.1, 0.8)}   # by spin sign
REFERENCE_COLOR = (0.1, 0.7, 0.2, 0.9)


@dataclass(frozen=True)
class MarkerSpec:
    """One marker: kind in {"line_list", "cylinder", "sphere"}; position (m, world) and
    orientation (w, x, y, z) of its pose; scale (m); color RGBA in [0, 1]; points (m, in the
    marker's own frame) for line lists."""

    ns: str
    id: int
    kind: str
    position: tuple
    orientation: tuple
    scale: tuple
    color: tuple
    points: tuple = ()


def rotor_positions(arm_length: float, frame: str = "plus") -> tuple:
    """(x, y, z) of rotors M1..M4 in the body frame (FLU), m."""
    if frame not in ("plus", "x"):
        raise ValueError(f"frame must be 'plus' or 'x', got {frame!r}")
    offset = 0.0 if frame == "plus" else 45.0
    out = []
    for a_deg in PLUS_ANGLES:
        a = math.radians(a_deg + offset)
        x, y = arm_length * math.cos(a), arm_length * math.sin(a)
        # sin/cos noise (1e-17 l) to exact zeros, as the mixer does
        out.append((x if abs(x) > 1e-12 * arm_length else 0.0,
                    y if abs(y) > 1e-12 * arm_length else 0.0, 0.0))
    return tuple(out)


def vehicle_markers(position, quat, arm_length: float, frame: str = "plus",
                    reference=None) -> list:
    """Markers of the vehicle at ``position`` (m, world) with attitude ``quat`` (w, x, y, z,
    body to world), and of the ``reference`` position when given."""
    pose = (tuple(float(v) for v in position), tuple(float(v) for v in quat))
    rotors = rotor_positions(arm_length, frame)
    arms = []
    for r in rotors:
        arms += [(0.0, 0.0, 0.0), r]
    out = [MarkerSpec("vehicle", 0, "line_list", *pose, (ARM_WIDTH, 0.0, 0.0), ARM_COLOR,
                      tuple(arms))]
    R = quat_to_matrix(*pose[1])
    d = 2.0 * ROTOR_RADIUS * arm_length
    for i, (r, spin) in enumerate(zip(rotors, SPIN)):
        world = tuple(pose[0][k] + R[k][0] * r[0] + R[k][1] * r[1] + R[k][2] * r[2]
                      for k in range(3))
        out.append(MarkerSpec("vehicle", 1 + i, "cylinder", world, pose[1],
                              (d, d, ROTOR_THICKNESS), ROTOR_COLORS[spin]))
    if reference is not None:
        out.append(MarkerSpec("reference", 0, "sphere", tuple(float(v) for v in reference),
                              (1.0, 0.0, 0.0, 0.0), (REFERENCE_DIAMETER,) * 3,
                              REFERENCE_COLOR))
    return out


def finite(position, quat) -> bool:
    return all(math.isfinite(v) for v in (*position, *quat))

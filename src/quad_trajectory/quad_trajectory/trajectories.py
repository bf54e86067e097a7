"""Reference trajectories (ROS-free): each is ``sample(t) -> Reference``.

t is the time since the trajectory started (s). Positions m, velocities m/s,
accelerations m/s^2, world ENU; yaw rad. Velocities and accelerations are the exact
derivatives of the positions (tested against finite differences).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
import math

from quad_core.types import Reference


def _check_finite(obj) -> None:
    for f in fields(obj):
        v = getattr(obj, f.name)
        vals = v if isinstance(v, tuple) else (v,)
        for x in vals:
            if not (isinstance(x, (int, float)) and math.isfinite(x)):
                raise ValueError(f"{f.name} must be finite, got {v!r}")


@dataclass
class Helix:
    """``paper_helix`` (docs/model.md §10): x = c_x + A cos(2 pi t/T), y = c_y + A sin(2 pi t/T),
    z = z0 + v_z t, yaw constant. Starts at (c_x + A, c_y, z0) = (2, 0, 2) by default."""

    radius: float = 2.0
    period: float = 20.0
    climb_rate: float = 0.05
    center: tuple = (0.0, 0.0)
    z0: float = 2.0
    yaw: float = 0.0

    def __post_init__(self):
        _check_finite(self)
        if self.period <= 0.0:
            raise ValueError(f"period must be positive, got {self.period}")

    def sample(self, t: float) -> Reference:
        w = 2.0 * math.pi / self.period
        c, s = math.cos(w * t), math.sin(w * t)
        a = self.radius
        return Reference(
            t,
            (self.center[0] + a * c, self.center[1] + a * s, self.z0 + self.climb_rate * t),
            (-a * w * s, a * w * c, self.climb_rate),
            (-a * w * w * c, -a * w * w * s, 0.0),
            self.yaw, 0.0)


@dataclass
class Circle(Helix):
    """A level circle: the helix with no climb."""

    climb_rate: float = 0.0


@dataclass
class FigureEight:
    """Lemniscate of Gerono in the xy plane: x = c_x + A sin(w t), y = c_y + B sin(2 w t)/2."""

    amplitude_x: float = 2.0
    amplitude_y: float = 2.0
    period: float = 20.0
    center: tuple = (0.0, 0.0)
    z0: float = 2.0
    yaw: float = 0.0

    def __post_init__(self):
        _check_finite(self)
        if self.period <= 0.0:
            raise ValueError(f"period must be positive, got {self.period}")

    def sample(self, t: float) -> Reference:
        w = 2.0 * math.pi / self.period
        ax, ay = self.amplitude_x, self.amplitude_y
        return Reference(
            t,
            (self.center[0] + ax * math.sin(w * t),
             self.center[1] + 0.5 * ay * math.sin(2 * w * t), self.z0),
            (ax * w * math.cos(w * t), ay * w * math.cos(2 * w * t), 0.0),
            (-ax * w * w * math.sin(w * t), -2.0 * ay * w * w * math.sin(2 * w * t), 0.0),
            self.yaw, 0.0)


@dataclass
class Hover:
    """Hold ``position`` until ``step_time``, then ``step_position`` (a step; 0 velocity)."""

    position: tuple = (0.0, 0.0, 2.0)
    step_position: tuple = (0.0, 0.0, 2.0)
    step_time: float = 0.0
    yaw: float = 0.0

    def __post_init__(self):
        _check_finite(self)

    def sample(self, t: float) -> Reference:
        p = self.step_position if t >= self.step_time else self.position
        return Reference(t, tuple(p), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.yaw, 0.0)


KINDS = {"paper_helix": Helix, "circle": Circle, "figure_eight": FigureEight, "hover": Hover}


def make_trajectory(kind: str, **params):
    """Build a trajectory by name (``paper_helix``, ``circle``, ``figure_eight``, ``hover``)."""
    try:
        cls = KINDS[kind]
    except KeyError:
        raise ValueError(f"unknown trajectory {kind!r}; choose one of {sorted(KINDS)}") from None
    names = {f.name for f in fields(cls)}
    unknown = set(params) - names
    if unknown:
        raise ValueError(f"{kind} has no parameter(s) {sorted(unknown)}; it takes {sorted(names)}")
    return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in params.items()})

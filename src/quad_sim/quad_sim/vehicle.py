"""Vehicle parameters: one dataclass, every entry with its unit and source.

``PAPER`` is Table 1 of the study as printed (with the swapped units of b and Jr put right,
docs/model.md §9). Its drag factor d = 1 N m s^2 is not physical; ``REALISTIC`` keeps every other
number and uses a drag factor of a real 10-inch propeller.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
import math


@dataclass(frozen=True)
class VehicleParams:
    mass: float = 1.8            # kg, Table 1
    gravity: float = 9.81        # m/s^2, Table 1
    arm_length: float = 0.225    # m, rotor to centre of mass, Table 1
    ixx: float = 0.022           # kg m^2, Table 1
    iyy: float = 0.022           # kg m^2, Table 1
    izz: float = 0.0439          # kg m^2, Table 1
    rotor_inertia: float = 1.38e-5   # kg m^2 (Table 1 prints N s^2: units swapped with b)
    thrust_factor: float = 3.7634e-5  # N s^2 (Table 1 prints kg m^2)
    drag_factor: float = 1.0     # N m s^2, Table 1 as printed (not physical, see REALISTIC)
    omega_min: float = 0.0       # rad/s, rotors cannot pull (not in the paper)
    omega_max: float = 500.0     # rad/s, thrust/weight = 2.1 (not in the paper)
    frame: str = "plus"          # "plus" (eq. 10, paper) or "x"
    motor_time_constant: float = 0.0  # s, first-order rotor lag; 0 = off (paper)
    linear_drag: float = 0.0     # N s/m, translational drag; 0 = off (paper)

    def hover_omega(self) -> float:
        """Rotor speed (rad/s) at which four rotors carry the weight: ~342 rad/s for PAPER."""
        return math.sqrt(self.mass * self.gravity / (4.0 * self.thrust_factor))

    def max_thrust(self) -> float:
        """Total thrust (N) with every rotor at omega_max."""
        return 4.0 * self.thrust_factor * self.omega_max ** 2

    def validate(self) -> None:
        """Raise ValueError naming the first parameter that makes no physical sense."""
        for name in ("mass", "gravity", "arm_length", "ixx", "iyy", "izz", "thrust_factor",
                     "drag_factor", "omega_max"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a positive finite number, got {v}")
        for name in ("rotor_inertia", "omega_min", "motor_time_constant", "linear_drag"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a non-negative finite number, got {v}")
        if self.omega_min >= self.omega_max:
            raise ValueError(f"omega_min ({self.omega_min}) must be below omega_max "
                             f"({self.omega_max})")
        if self.frame not in ("plus", "x"):
            raise ValueError(f"frame must be 'plus' or 'x', got {self.frame!r}")
        if self.max_thrust() <= self.mass * self.gravity:
            raise ValueError(f"omega_max {self.omega_max} rad/s cannot lift the vehicle "
                             f"(hover needs {self.hover_omega():.0f} rad/s)")

    def as_dict(self) -> dict:
        return asdict(self)

    def with_(self, **changes) -> "VehicleParams":
        return replace(self, **changes)


PAPER = VehicleParams()
# d/b ~ 0.016 m is typical of 10-inch propellers (e.g. APC 10x4.7 data).
REALISTIC = replace(PAPER, drag_factor=6.0e-7)
PRESETS = {"paper": PAPER, "realistic": REALISTIC}

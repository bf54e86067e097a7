"""The backstepping position loop as the graph's registry sees it (entry point
``backstepping`` of group quad_core.loops in setup.py): its parameters, the law they make
and the gains the GA may tune. ROS-free."""
from __future__ import annotations

from dataclasses import dataclass
import math

from quad_backstepping.backstepping import (PAPER_GAINS, BacksteppingController,
                                            BacksteppingLimits, validate_gains)
from quad_core.contract import POSITION_LOOP, Loop
from quad_core.disturbance import bandwidth_param, max_accel_param, observer_args
from quad_core.params import Gain, param


def _gain(i: int, what: str):
    return param(float(PAPER_GAINS[i - 1]),
                 f"backstepping gain k{i} ({what} error), 1/s, must be > 0", 0.0, 1000.0)


@dataclass(frozen=True)
class BacksteppingParams:
    """``ros2 param set /backstepping k1 20.0``; the defaults are Table 1's."""

    k1: float = _gain(1, "z position")
    k2: float = _gain(2, "z velocity")
    k3: float = _gain(3, "x position")
    k4: float = _gain(4, "x velocity")
    k5: float = _gain(5, "y position")
    k6: float = _gain(6, "y velocity")
    mass: float = param(1.8, "kg, vehicle mass the controller assumes", 0.01, 1000.0)
    gravity: float = param(9.81, "m/s^2", 0.1, 100.0)
    max_tilt_deg: float = param(35.0, "deg, tilt limit of the commanded attitude", 1.0, 89.0)
    max_thrust: float = param(33.9, "N, thrust limit (0.9 of the rotors' maximum)", 0.01, 1e4)
    min_vertical_accel: float = param(0.5, "m/s^2, lower bound on the commanded A_z",
                                      0.01, 100.0)
    disturbance_observer: bool = param(
        False, "offset-free option: subtract the disturbance observer's estimate in the "
        "backstepping law (false: the paper's law; docs/offset_free.md)")
    observer_bandwidth: float = bandwidth_param()
    observer_max_accel: float = max_accel_param()

def build(p: BacksteppingParams) -> BacksteppingController:
    gains = validate_gains([p.k1, p.k2, p.k3, p.k4, p.k5, p.k6])
    limits = BacksteppingLimits(max_tilt=math.radians(p.max_tilt_deg),
                                max_thrust=p.max_thrust,
                                min_vertical_accel=p.min_vertical_accel)
    return BacksteppingController(p.mass, p.gravity, gains, limits, **observer_args(p))


# What the GA may tune (./quad tune), within its declared range: (k1, k2) act on z, (k3, k4)
# on x, (k5, k6) on y (the study's per-axis GAs).
TUNING = tuple(Gain(f"k{i}", 0.5, 30.0, "zzxxyy"[i - 1]) for i in range(1, 7))

BACKSTEPPING = Loop(POSITION_LOOP, "backstepping", "quad_backstepping", "controller",
                    "backstepping", BacksteppingParams, build, TUNING, study=True,
                    baseline="paper")      # the GA starts from Table 1

"""Position loop: the Lyapunov backstepping law of section 3.1, corrected (docs/model.md §4, §5).

Per axis i with gains (ka, kb) -- z: (k1, k2), x: (k3, k4), y: (k5, k6):

    e1 = r - p                      tracking error                   (eq. 19)
    de1 = r_dot - v                                                   (eq. 20)
    e2 = v - r_dot - ka e1          distance to the virtual control  (eq. 25)
    a  = r_ddot + ka de1 + e1 - kb e2                                 (eq. 30, times 1/g(z))

With p_ddot = a this gives V = (e1^2 + e2^2)/2 and V_dot = -ka e1^2 - kb e2^2 (eq. 31).
Eq. (30) as printed omits gravity; the thrust must carry it: A = (a_x, a_y, a_z + g),
U1 = m |A|. Eqs. (32)-(33) approximate the inversion of R e_z = A/|A|; this module uses the
exact one:

    phi_d   = asin((A_x sin psi - A_y cos psi) / |A|)
    theta_d = atan2(A_x cos psi + A_y sin psi, A_z)

Limits, applied in this order (what the vehicle gets at each limit):
  1. descent: A_z >= min_vertical_accel (rotors cannot pull down; below that the vehicle
     falls no faster than min_vertical_accel - g);
  2. tilt: the horizontal part of A is scaled down so the tilt stays <= max_tilt; the
     vertical part (altitude) keeps priority;
  3. thrust: U1 <= max_thrust: the horizontal part is scaled down first; if the vertical
     part alone needs more, U1 = max_thrust straight up.
Each active limit is named in ``AttitudeCommand.saturated``.

Offset-free option (``disturbance_observer=True``; off by default, and then the law above
is computed exactly as without it): a disturbance observer estimates the unmodelled
acceleration d of p_ddot = U1/m R e_z - g e_z + d (wind, a wrong mass, drag) from the
measured velocity and attitude, through two first-order lags of bandwidth L in series
(d1_dot = L (d - d1), d_hat_dot = L (d1 - d_hat)), and the law uses a - d_hat instead of a.
With delta = d - d_hat, delta1 = d - d1 and V = (e1^2 + e2^2 + (delta^2 + delta1^2)/(kb L))/2,
a constant d gives
    V_dot = -ka e1^2 - kb (e2 - delta/(2 kb))^2 - 3/(4 kb) (delta - 2 delta1/3)^2
            - 2/(3 kb) delta1^2 < 0
(docs/offset_free.md: the argument, its limits and the measurements).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from quad_core.disturbance import BANDWIDTH, MAX_ACCEL, OffsetFree
from quad_core.types import AttitudeCommand, Reference, VehicleState

PAPER_GAINS = (13.24, 12.54, 14.02, 13.30, 16.43, 15.98)  # k1..k6, Table 1


@dataclass
class BacksteppingLimits:
    max_tilt: float = math.radians(35.0)   # rad
    max_thrust: float = 33.9               # N (0.9 of the rotors' 37.6 N)
    min_vertical_accel: float = 0.5        # m/s^2, lower bound on A_z

    def validate(self) -> None:
        if not (0.0 < self.max_tilt < math.pi / 2):
            raise ValueError(f"max_tilt must be in (0, pi/2) rad, got {self.max_tilt}")
        if not (math.isfinite(self.max_thrust) and self.max_thrust > 0.0):
            raise ValueError(f"max_thrust must be positive, got {self.max_thrust}")
        if not (math.isfinite(self.min_vertical_accel) and self.min_vertical_accel > 0.0):
            raise ValueError("min_vertical_accel must be positive")


def validate_gains(gains) -> tuple:
    """Return the six gains as floats; raise ValueError unless each is finite and > 0."""
    gains = tuple(gains)
    if len(gains) != 6:
        raise ValueError(f"expected 6 gains k1..k6, got {len(gains)}")
    for i, k in enumerate(gains, start=1):
        if not (isinstance(k, (int, float)) and math.isfinite(k) and k > 0.0):
            raise ValueError(f"k{i} must be a positive finite number (Lyapunov stability "
                             f"needs k > 0), got {k!r}")
    return tuple(float(k) for k in gains)


def axis_accel(ka: float, kb: float, r: float, rd: float, rdd: float, p: float,
               v: float) -> tuple:
    """Backstepping acceleration for one axis; returns (a, e1, e2)."""
    e1 = r - p
    de1 = rd - v
    e2 = v - rd - ka * e1
    return rdd + ka * de1 + e1 - kb * e2, e1, e2


class BacksteppingController(OffsetFree):
    """The position-loop block of Figure 2: (state, reference) -> (phi_d, theta_d, psi_d, U1)."""

    def __init__(self, mass: float, gravity: float, gains=PAPER_GAINS,
                 limits: BacksteppingLimits | None = None, *,
                 disturbance_observer: bool = False,
                 observer_bandwidth: float = BANDWIDTH,
                 observer_max_accel: float = MAX_ACCEL):
        if not (mass > 0.0 and gravity > 0.0):
            raise ValueError("mass and gravity must be positive")
        self.mass = mass
        self.gravity = gravity
        self.set_gains(gains)
        self.set_limits(limits or BacksteppingLimits())
        self._attach_observer(disturbance_observer, observer_bandwidth, observer_max_accel,
                              gravity)

    def set_gains(self, gains) -> None:
        self.gains = validate_gains(gains)

    def set_limits(self, limits: BacksteppingLimits) -> None:
        limits.validate()
        # The thrust band [m a_min, max_thrust] must be in order and contain the hover
        # thrust m g, or no command could ever hold the vehicle up.
        weight = self.mass * self.gravity
        if limits.max_thrust <= weight:
            raise ValueError(f"max_thrust {limits.max_thrust} N must exceed the weight "
                             f"m g = {weight:.3f} N (no thrust left to hover or climb)")
        if self.mass * limits.min_vertical_accel >= limits.max_thrust:
            raise ValueError(f"limits out of order: mass * min_vertical_accel = "
                             f"{self.mass * limits.min_vertical_accel:.3f} N is not below "
                             f"max_thrust {limits.max_thrust} N")
        if limits.min_vertical_accel >= self.gravity:
            raise ValueError(f"min_vertical_accel {limits.min_vertical_accel} m/s^2 must be "
                             f"below gravity {self.gravity} (else the vehicle cannot descend)")
        self.limits = limits

    def update(self, state: VehicleState, ref: Reference) -> AttitudeCommand:
        k1, k2, k3, k4, k5, k6 = self.gains
        p, v = state.position, state.velocity
        ax, _, _ = axis_accel(k3, k4, ref.position[0], ref.velocity[0], ref.acceleration[0],
                              p[0], v[0])
        ay, _, _ = axis_accel(k5, k6, ref.position[1], ref.velocity[1], ref.acceleration[1],
                              p[1], v[1])
        az, _, _ = axis_accel(k1, k2, ref.position[2], ref.velocity[2], ref.acceleration[2],
                              p[2], v[2])
        if not self.observer.enabled:
            return self.attitude_from_accel(ax, ay, az, ref.yaw, ref.t)
        return self.observed(state, ref.t, lambda d: self.attitude_from_accel(
            ax - d[0], ay - d[1], az - d[2], ref.yaw, ref.t))

    def attitude_from_accel(self, ax: float, ay: float, az: float, yaw: float,
                            t: float = 0.0) -> AttitudeCommand:
        """Invert R(phi, theta, psi) e_z U1/m = (ax, ay, az + g) with the limits applied."""
        lim = self.limits
        m = self.mass
        sat = []
        Az = az + self.gravity
        if Az < lim.min_vertical_accel:
            Az = lim.min_vertical_accel
            sat.append("descent")
        h = math.hypot(ax, ay)
        h_tilt = Az * math.tan(lim.max_tilt)
        a_max = lim.max_thrust / m
        if Az >= a_max:
            Az, h_thrust = a_max, 0.0
        else:
            h_thrust = math.sqrt(a_max * a_max - Az * Az)
        h_max = min(h_tilt, h_thrust)
        if h > h_max:
            sat.append("tilt" if h_tilt <= h_thrust else "thrust")
            scale = h_max / h
            ax, ay = ax * scale, ay * scale
        elif Az == a_max:
            sat.append("thrust")
        norm = math.sqrt(ax * ax + ay * ay + Az * Az)
        sp, cp = math.sin(yaw), math.cos(yaw)
        s = (ax * sp - ay * cp) / norm
        roll = math.asin(max(-1.0, min(1.0, s)))
        pitch = math.atan2(ax * cp + ay * sp, Az)
        return AttitudeCommand(t, roll, pitch, yaw, m * norm, tuple(sat))

"""The disturbance observer of the offset-free position loops (docs/offset_free.md): an
estimate of the unmodelled acceleration d of

    p_ddot = U1/m R e_z - g e_z + d          (world frame; m: the controller's model mass)

from the measured velocity and attitude. d is the wind over the true mass, drag, and the
effect of a wrong mass. Used by quad_backstepping (``disturbance_observer``) and quad_se3
(``disturbance_observer``), each subtracting d_hat from its desired acceleration.

Over each control interval [t0, t]:

    applied = U1(t0)/m (R(t0) + R(t)) e_z / 2 - g e_z       (R: measured attitude)
    r       = (v(t) - v(t0)) / (t - t0) - applied            (the residual: d, plus noise)
    d1_dot = L (r - d1),  d_hat_dot = L (d1 - d_hat)         (two lags in series)

integrated exactly with the residual held over the interval; both lags are clipped to
+-max_accel. After a step at a limit of the law (tilt, thrust, descent) the interval's
residual is not used (r = 0: the estimate bleeds towards 0). A repeated stamp or a gap of
more than MAX_DT holds the estimate; time going backwards resets it. ROS-free.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from quad_core.params import param

BANDWIDTH = 15.0     # rad/s, default L of the disturbance observer
BANDWIDTH_RANGE = (0.1, 100.0)
MAX_ACCEL = 5.0      # m/s^2, default bound on each component of d_hat
MAX_ACCEL_RANGE = (0.1, 50.0)
MAX_DT = 0.5         # s: a longer gap between two steps restarts the difference


@dataclass
class ObserverConfig:
    """Settings of the disturbance observer (docs/offset_free.md).

    enabled: subtract the estimate in the law (False: the plain law, the observer idle);
    bandwidth: L, rad/s, in [0.1, 100]: d_hat follows d as 1/(1 + s/L)^2;
    max_accel: m/s^2, in [0.1, 50]: each component of d_hat is clipped to +-max_accel.
    """

    enabled: bool = False
    bandwidth: float = BANDWIDTH
    max_accel: float = MAX_ACCEL

    def validate(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"disturbance_observer must be true or false, got "
                             f"{self.enabled!r}")
        for name, v, (lo, hi), unit in (
                ("observer_bandwidth", self.bandwidth, BANDWIDTH_RANGE, "rad/s"),
                ("observer_max_accel", self.max_accel, MAX_ACCEL_RANGE, "m/s^2")):
            if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} must be a number in [{lo}, {hi}] {unit}, "
                                 f"got {v!r}")

    @classmethod
    def checked(cls, enabled, bandwidth, max_accel) -> "ObserverConfig":
        """The validated config, its numbers as floats; ValueError naming a bad one."""
        cfg = cls(enabled, bandwidth, max_accel)
        cfg.validate()
        cfg.bandwidth, cfg.max_accel = float(cfg.bandwidth), float(cfg.max_accel)
        return cfg


def bandwidth_param():
    """The ``observer_bandwidth`` parameter field of an offset-free law's parameters."""
    return param(BANDWIDTH, "rad/s, bandwidth L of the disturbance observer (two "
                 "first-order lags in series)", *BANDWIDTH_RANGE)


def max_accel_param():
    """The ``observer_max_accel`` parameter field of an offset-free law's parameters."""
    return param(MAX_ACCEL, "m/s^2, bound on each component of the estimated disturbance "
                 "acceleration", *MAX_ACCEL_RANGE)


def observer_args(p) -> dict:
    """The law's keyword arguments from parameters declaring ``disturbance_observer`` (each
    law's own switch and default), ``bandwidth_param()`` and ``max_accel_param()``."""
    return {"disturbance_observer": p.disturbance_observer,
            "observer_bandwidth": p.observer_bandwidth,
            "observer_max_accel": p.observer_max_accel}


def thrust_direction(quat) -> tuple:
    """R e_z in the world frame for the unit quaternion (w, x, y, z) (body to world)."""
    w, x, y, z = quat
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


class DisturbanceObserver:
    """The two-lag estimate of d. Per step: ``estimate(t, v, n)`` (n = R e_z of the
    measured state) gives d_hat for the law; then ``record(t, v, n, U1/m, limited)`` keeps
    the step's sample for the next interval."""

    def __init__(self, config: ObserverConfig, gravity: float):
        self.config = config
        self.gravity = gravity
        self.reset()

    def reset(self) -> None:
        """Forget the estimate and the last sample (a new episode)."""
        self.d_hat = (0.0, 0.0, 0.0)   # m/s^2, world: estimated unmodelled acceleration
        self._d1 = (0.0, 0.0, 0.0)     # m/s^2: the first of the two lags
        self._last = None              # (t, v, R e_z, U1/m, limited) of the previous step

    def record(self, t: float, velocity, n: tuple, specific_thrust: float,
               limited: bool) -> None:
        self._last = (t, tuple(velocity), n, specific_thrust, bool(limited))

    def estimate(self, t: float, velocity, n1: tuple) -> tuple:
        """Advance the observer over [t0, t]; return d_hat (m/s^2, world). ``n1``: R e_z
        of the state measured at t.

        The residual r = (v - v0)/dt - (U1(t0)/m (n0 + n1)/2 - g e_z), held over the
        interval, drives the two lags, integrated exactly: with x1 = d1 - r,
        x2 = d_hat - r and k = exp(-L dt), x1 <- k x1 and x2 <- k (x2 + L dt x1). Both are
        clipped to +-max_accel. After a step at a limit of the law r = 0.
        """
        last = self._last
        if last is None:
            return self.d_hat
        t0, v0, n0, f0, limited = last
        dt = t - t0
        if dt < 0.0:                          # the episode restarted
            self.reset()
            return self.d_hat
        if dt == 0.0 or dt > MAX_DT:          # a repeated stamp, or a gap: hold
            return self.d_hat
        cfg = self.config
        keep = math.exp(-cfg.bandwidth * dt)
        ldt = cfg.bandwidth * dt
        lim = cfg.max_accel
        if limited:
            r_in = (0.0, 0.0, 0.0)
        else:
            v = velocity
            r_in = tuple((v[i] - v0[i]) / dt - 0.5 * f0 * (n0[i] + n1[i])
                         + (self.gravity if i == 2 else 0.0) for i in range(3))
        d1, d_hat = [], []
        for i in range(3):
            r = r_in[i]
            x1, x2 = self._d1[i] - r, self.d_hat[i] - r
            d1.append(max(-lim, min(lim, r + keep * x1)))
            d_hat.append(max(-lim, min(lim, r + keep * (x2 + ldt * x1))))
        self._d1 = tuple(d1)
        self.d_hat = tuple(d_hat)
        return self.d_hat


class OffsetFree:
    """What an offset-free position law shares: its observer (``observer``: the validated
    config, ``d_hat``, ``reset()``) and the step around its own law (``observed``)."""

    def _attach_observer(self, enabled, bandwidth, max_accel, gravity: float) -> None:
        self.observer = ObserverConfig.checked(enabled, bandwidth, max_accel)
        self._dob = DisturbanceObserver(self.observer, gravity)

    @property
    def d_hat(self) -> tuple:
        """The disturbance estimate, m/s^2, world (0 with the option off)."""
        return self._dob.d_hat

    def reset(self) -> None:
        """Forget the disturbance estimate and the observer's last sample (a new episode).
        With the option off there is nothing to forget: the law is memoryless. The
        observer also resets itself when the reference time goes backwards."""
        self._dob.reset()

    def observed(self, state, t: float, law):
        """``law(d_hat)`` (an AttitudeCommand) for the state measured at ``t``, then the
        step's sample (its specific thrust and whether a limit acted) kept for the next."""
        n = thrust_direction(state.quat)
        cmd = law(self._dob.estimate(t, state.velocity, n))
        self._dob.record(t, state.velocity, n, cmd.thrust / self.mass, bool(cmd.saturated))
        return cmd

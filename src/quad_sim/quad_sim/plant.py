"""The simulated vehicle (ROS-free): rotors, mixing, rigid body, disturbances, sensors.

A :class:`Plant` holds the true state. :meth:`Plant.step` takes the commanded
(U1, U2, U3, U4), allocates rotor speeds through the mixer with their limits (saturation
is real), holds them for one control period and integrates the rigid body with RK4 in
sub-steps of at most ``max_substep`` seconds. :meth:`Plant.measure` returns what the
sensors see (with seeded noise when enabled).

Every way a flight can end is a named :class:`Outcome`, never an exception.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import random

from quad_core import lockstep
from quad_sim.dynamics import derivative, rk4_steps
from quad_core.contract import omega_d
from quad_sim.mixer import Mixer
from quad_core.rotation import euler_to_quat
from quad_core.types import VehicleState
from quad_sim.vehicle import VehicleParams


class Outcome:
    """Exit statuses of a flight (strings, so they go into JSON and messages as they are)."""

    RUNNING = lockstep.RUNNING
    FINISHED = lockstep.FINISHED       # reached the episode duration
    DIVERGED = lockstep.DIVERGED       # a state became NaN or infinite
    FLEW_AWAY = lockstep.FLEW_AWAY     # farther than max_distance from the origin
    TUMBLED = lockstep.TUMBLED         # tilt beyond 90 degrees: upside down
    COMMAND_TIMEOUT = lockstep.COMMAND_TIMEOUT  # lockstep: a controller did not answer in time
    ABORTED = lockstep.ABORTED                  # stopped by the user (Ctrl-C) or a reset
    RECORD_TIMEOUT = lockstep.RECORD_TIMEOUT    # lockstep: the recorder stopped acknowledging


@dataclass
class Disturbances:
    """Switchable, seeded disturbances. All off by default (the paper's simulation)."""

    wind_force: tuple = (0.0, 0.0, 0.0)   # N, world: constant wind load
    gust_std: float = 0.0                 # N: std-dev of each axis' gust force
    gust_time_constant: float = 2.0       # s: Gauss-Markov correlation time of gusts
    position_noise: float = 0.0           # m, std-dev of the measured position
    velocity_noise: float = 0.0           # m/s
    attitude_noise: float = 0.0           # rad, on each Euler angle
    rate_noise: float = 0.0               # rad/s, on each body rate
    seed: int = 0

    def validate(self) -> None:
        for name in ("gust_std", "gust_time_constant", "position_noise", "velocity_noise",
                     "attitude_noise", "rate_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a non-negative finite number, got {v}")
        if self.gust_time_constant <= 0.0:
            raise ValueError("gust_time_constant must be positive")
        if not all(math.isfinite(v) for v in self.wind_force):
            raise ValueError(f"wind_force must be finite, got {self.wind_force}")


# RK4 sub-step: 4 per 10 ms control period. Position error against a 16x finer step is
# ~1 nm after 2 s of tumbling at 5 rad/s (h^4: 3e-11 m at 1 ms, 2e-8 m at 5 ms; tested), five
# orders below the tracking error, and the closed loop flies the same to its round-off
# floor (1e-7 m) from 0.25 to 5 ms; each halving of the step doubles the plant's cost.
MAX_SUBSTEP = 0.0025


class Plant:
    """Quadcopter plant: call :meth:`reset`, then :meth:`step` once per control period."""

    def __init__(self, params: VehicleParams, disturbances: Disturbances | None = None,
                 max_substep: float = MAX_SUBSTEP, max_distance: float = 1000.0):
        params.validate()
        self.params = params
        self.dist = disturbances or Disturbances()
        self.dist.validate()
        if not 0.0 < max_substep <= 0.01:
            raise ValueError(f"max_substep must be in (0, 0.01] s, got {max_substep}")
        self.max_substep = max_substep
        self.max_distance = max_distance
        self.mixer = Mixer.from_params(params)
        self.reset()

    def reset(self, position=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
              omega=(0.0, 0.0, 0.0), t: float = 0.0) -> None:
        """Put the vehicle in the given state; rotors start at hover speed; RNGs re-seeded."""
        q = euler_to_quat(*euler)
        self.s = [*map(float, position), *map(float, velocity), *q, *map(float, omega)]
        self.t = float(t)
        h = self.params.hover_omega()
        self.omega = (h, h, h, h)           # rad/s, actual rotor speeds
        self.applied = (self.params.mass * self.params.gravity, 0.0, 0.0, 0.0)
        self.saturated = False
        self._rng = random.Random(self.dist.seed)
        self._gust = [0.0, 0.0, 0.0]
        self._wind = (None, None)
        self.outcome = Outcome.RUNNING

    def state(self) -> VehicleState:
        """The true state."""
        s = self.s
        return VehicleState(self.t, tuple(s[0:3]), tuple(s[3:6]), tuple(s[6:10]),
                            tuple(s[10:13]))

    @property
    def noise_free(self) -> bool:
        """True when :meth:`measure` reports the true state (no sensor noise configured)."""
        d = self.dist
        return not (d.position_noise or d.velocity_noise or d.attitude_noise or d.rate_noise)

    def measure(self) -> VehicleState:
        """What the sensors report: the true state plus the configured (seeded) noise."""
        d = self.dist
        st = self.state()
        if self.noise_free:
            return st
        g = self._rng.gauss
        pos = tuple(v + g(0.0, d.position_noise) for v in st.position)
        vel = tuple(v + g(0.0, d.velocity_noise) for v in st.velocity)
        phi, theta, psi = st.euler()
        quat = euler_to_quat(phi + g(0.0, d.attitude_noise), theta + g(0.0, d.attitude_noise),
                             psi + g(0.0, d.attitude_noise))
        om = tuple(v + g(0.0, d.rate_noise) for v in st.omega)
        return VehicleState(st.t, pos, vel, quat, om)

    def step(self, u_cmd, duration: float) -> str:
        """Apply command U = (U1, U2, U3, U4) for ``duration`` s; return the outcome.

        The command goes through the mixer: rotor speeds are clipped to their limits and
        the vehicle feels only what the clipped rotors produce (``self.applied``).
        """
        if self.outcome != Outcome.RUNNING:
            return self.outcome
        if not all(map(math.isfinite, u_cmd)):
            # The nodes refuse non-finite commands before they get here; the plant still
            # never integrates one.
            raise ValueError(f"non-finite command {u_cmd}")
        p = self.params
        cmd_omega, self.saturated = self.mixer.allocate(u_cmd)
        tau_m = p.motor_time_constant
        # The rotor lag holds each sub-step's wrench: resolve it (h <= tau / 20) too.
        h_max = min(self.max_substep, tau_m / 20.0) if tau_m > 0.0 else self.max_substep
        n = max(1, int(math.ceil(duration / h_max - 1e-9)))
        h = duration / n
        lag = 1.0 - math.exp(-h / tau_m) if tau_m > 0.0 else 1.0
        d = self.dist
        gust_on = d.gust_std > 0.0
        if gust_on:
            # Gauss-Markov gust, updated once per control period (seeded).
            a = math.exp(-duration / d.gust_time_constant)
            sig = d.gust_std * math.sqrt(1.0 - a * a)
            self._gust = [a * gi + self._rng.gauss(0.0, sig) for gi in self._gust]
            f_ext = tuple(w + g for w, g in zip(d.wind_force, self._gust))
        else:
            # Wind plus the zero gust, added once per wind vector (w + 0.0 as above).
            if self._wind[0] is not d.wind_force:
                self._wind = (d.wind_force, tuple(w + 0.0 for w in d.wind_force))
            f_ext = self._wind[1]
        s = self.s
        omega = self.omega
        mixer = self.mixer
        try:
            if lag < 1.0:
                # Motor lag: the rotor speeds, hence the wrench, change every sub-step.
                for _ in range(n):
                    omega = tuple(o + (c - o) * lag for o, c in zip(omega, cmd_omega))
                    w = (omega[0] ** 2, omega[1] ** 2, omega[2] ** 2, omega[3] ** 2)
                    u = mixer.wrench(w)
                    s = rk4_steps(s, h, 1, u[0], u[1:], omega_d(omega), p, f_ext)
            else:
                # No lag: the rotors hold their speeds for the whole period, so the wrench is
                # the same at every sub-step; one fused call integrates all of them.
                omega = cmd_omega
                w = (omega[0] ** 2, omega[1] ** 2, omega[2] ** 2, omega[3] ** 2)
                u = mixer.wrench(w)
                s = rk4_steps(s, h, n, u[0], u[1:], omega_d(omega), p, f_ext)
        except (OverflowError, ZeroDivisionError):
            self.outcome = Outcome.DIVERGED
            return self.outcome
        self.s = s
        self.omega = omega
        self.applied = u
        self.t += duration
        self.outcome = self._check()
        return self.outcome

    def _check(self) -> str:
        s = self.s
        if not all(map(math.isfinite, s)):
            return Outcome.DIVERGED
        if s[0] ** 2 + s[1] ** 2 + s[2] ** 2 > self.max_distance ** 2:
            return Outcome.FLEW_AWAY
        # R33 = cos(tilt) < 0: the body z axis points down.
        if 1.0 - 2.0 * (s[7] ** 2 + s[8] ** 2) < 0.0:
            return Outcome.TUMBLED
        return Outcome.RUNNING

    def acceleration(self) -> tuple:
        """World acceleration (m/s^2) at the current state under the wrench held over the
        period that just ended (rotor speeds, wind and gust as applied): what an
        accelerometer feels at this instant (quad_sim.sensors)."""
        u = self.applied
        f_ext = tuple(w + g for w, g in zip(self.dist.wind_force, self._gust))
        return derivative(self.s, u[0], u[1:], omega_d(self.omega), self.params, f_ext)[3:6]

    def tilt(self) -> float:
        """Angle (rad) between the body z axis and the world z axis."""
        s = self.s
        c = 1.0 - 2.0 * (s[7] ** 2 + s[8] ** 2)
        return math.acos(max(-1.0, min(1.0, c)))

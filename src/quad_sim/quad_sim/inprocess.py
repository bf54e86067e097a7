"""The whole loop of Figure 2 composed in one process, without ROS.

Same objects the nodes wrap (trajectory, a position loop, an attitude loop, plant), same
order of operations as one lockstep cycle of the graph. Used by unit tests, by the benchmark
(to price the middleware) and for quick design studies.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quad_core.contract import omega_d
from quad_sim.plant import Outcome, Plant


@dataclass
class FlightLog:
    """Time series of a flight, one row per control step (arrays of shape (n, k))."""

    t: list = field(default_factory=list)
    pos: list = field(default_factory=list)
    ref: list = field(default_factory=list)
    euler: list = field(default_factory=list)
    att_sp: list = field(default_factory=list)
    u: list = field(default_factory=list)
    outcome: str = Outcome.RUNNING
    mpc_failures: int = 0

    def arrays(self):
        return {k: np.asarray(getattr(self, k)) for k in ("t", "pos", "ref", "euler", "att_sp",
                                                          "u")}

    def max_error_after(self, t0: float) -> np.ndarray:
        """Max |reference - position| per axis over t >= t0 (inf if the flight ended sooner)."""
        a = self.arrays()
        m = a["t"] >= t0
        if not m.any():
            return np.full(3, np.inf)
        return np.max(np.abs(a["pos"][m] - a["ref"][m]), axis=0)


def fly(plant: Plant, trajectory, position_law, attitude_law, duration: float,
        period: float, initial_position=(0.0, 0.0, -1.0),
        initial_euler=(0.0, 0.0, 0.0), observer=None) -> FlightLog:
    """Fly ``trajectory`` for ``duration`` s with one control step every ``period`` s.

    Any pair of loops: ``position_law.update(state, ref)`` -> AttitudeCommand,
    ``attitude_law.torque(t, state, setpoint, omega_d)`` -> (U2, U3, U4), what the loop
    nodes call (quad_core.loop_nodes); both are reset first where they have a reset.
    ``observer``: None, the loops get ``plant.measure()``; else an object whose
    ``observe(t_ns, plant)`` gives the state they get (quad_estimator.observer: sensors and
    the filter) and whose ``restart()`` starts its episode."""
    plant.reset(position=initial_position, euler=initial_euler)
    for law in (position_law, attitude_law):
        if hasattr(law, "reset"):
            law.reset()
    log = FlightLog()
    steps = int(round(duration / period))
    exact = plant.noise_free and observer is None   # then the measured attitude is true
    if observer is not None:
        observer.restart()
    period_ns = int(round(period * 1e9))
    for k in range(steps + 1):
        # Time as the graph has it: integer ns since the episode start, then seconds
        # (k * period differs from it in the last bits, which the loop can amplify).
        t = (k * period_ns) * 1e-9
        meas = plant.measure() if observer is None else observer.observe(k * period_ns, plant)
        ref = trajectory.sample(t)
        cmd = position_law.update(meas, ref)
        setpoint = (cmd.roll, cmd.pitch, cmd.yaw)
        tau = tuple(attitude_law.torque(t, meas, setpoint, omega_d(plant.omega)))
        log.t.append(t)
        log.pos.append(plant.s[0:3])
        log.ref.append(ref.position)
        log.euler.append(meas.euler() if exact else plant.state().euler())
        log.att_sp.append(setpoint)
        log.u.append((cmd.thrust, *tau))
        if k == steps:
            break
        out = plant.step((cmd.thrust, *tau), period)
        if out != Outcome.RUNNING:
            log.outcome = out
            break
    if log.outcome == Outcome.RUNNING:
        log.outcome = Outcome.FINISHED
    log.mpc_failures = getattr(attitude_law, "failures", 0)
    return log

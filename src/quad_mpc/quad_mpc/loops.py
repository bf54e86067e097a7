"""The LPV-MPC attitude loop as the graph's registry sees it (entry point ``mpc`` of group
quad_core.loops in setup.py): its parameters (quad_mpc.config.MpcConfig), the law they make
and the gains the GA may tune. ROS-free; OSQP loads only where a law is built."""
from __future__ import annotations

from quad_core.contract import ATTITUDE_LOOP, Loop
from quad_core.params import Gain
from quad_mpc.config import MpcConfig


def build(cfg: MpcConfig):
    """The LPV-MPC of ``cfg`` (a quad_mpc.mpc.LpvMpc; ValueError when ``cfg`` is not a
    well-posed problem: Nu > Np, negative weights, ...)."""
    from quad_mpc.mpc import LpvMpc
    return LpvMpc(cfg)


def step_time_ms(cfg: MpcConfig, steps: int = 5) -> float:
    """Median wall time (ms) of one MPC step near hover with ``cfg``."""
    import statistics
    import time
    m = build(cfg)
    out = []
    for k in range(steps):
        t0 = time.perf_counter()
        m.update((0.01 * k, -0.01 * k, 0.0), (0.0, 0.0, 0.0), (0.05, 0.05, 0.0), 0.0)
        out.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(out)


def step_time_advice(cfg: MpcConfig) -> str:
    """A warning when one MPC step takes longer than its sample time: the attitude loop then
    cannot run at the control rate (real time misses deadlines; lockstep crawls). Timed on
    an instance of its own, so the flying one's warm start is untouched."""
    ms = step_time_ms(cfg)
    if ms <= 1e3 * cfg.ts:
        return ""
    return (f"horizon {cfg.horizon} / control_horizon {cfg.control_horizon}: one MPC step "
            f"takes {ms:.1f} ms here, more than the {cfg.ts * 1e3:g} ms sample time: the "
            f"attitude loop cannot keep the control rate (real time misses deadlines, "
            f"lockstep runs {ms / (1e3 * cfg.ts):.1f}x slower than real time)")


# What the GA may tune: the stage weights and the rate weights, roll and pitch together.
TUNING = (Gain("q", 1e3, 1e6, index=(0, 1)), Gain("q", 1e3, 1e6, index=(2,)),
          Gain("q_rate", 1.0, 3000.0, index=(0, 1)), Gain("q_rate", 1.0, 3000.0, index=(2,)))

MPC = Loop(ATTITUDE_LOOP, "mpc", "quad_mpc", "controller", "mpc", MpcConfig, build, TUNING,
           study=True, advice=step_time_advice)

"""``controller`` node of quad_mpc: the attitude loop of Figure 2 (LPV-MPC on OSQP).

Inputs, paired by identical stamps: ``state`` (nav_msgs/Odometry), ``attitude_setpoint``
(geometry_msgs/QuaternionStamped) and ``rotor_speeds`` (sensor_msgs/JointState, for the
scheduling variable Omega_d). Output with the same stamp: ``torque``
(geometry_msgs/WrenchStamped, torque = (U2, U3, U4) N m).

All of MpcConfig are parameters; a change rebuilds the QP (the new problem is checked
first: Nu > Np, negative weights, ... are refused with the reason). ``~/reset``
(std_srvs/Trigger) forgets the warm start, for reproducible episodes. A solver failure is
answered with the fallback of quad_mpc.mpc and counted in /diagnostics as a fault (not as
refused input), never a crash. The node itself is quad_core.loop_nodes.AttitudeLoopNode,
as for every attitude loop, reconfiguring its MPC in place on a parameter change.
"""
from __future__ import annotations

from quad_core.loop_nodes import AttitudeLoopNode
from quad_core.node_tools import Gain, Param
from quad_mpc.mpc import LpvMpc, MpcConfig

D = MpcConfig()
PARAMS = [
    Param("ts", D.ts, "s, prediction sample time of the MPC model", 1e-4, 10.0),
    Param("horizon", D.horizon, "Np, prediction horizon (steps)", 1, 200),
    Param("control_horizon", D.control_horizon, "Nu <= Np, control horizon (steps)", 1, 200),
    Param("q", list(D.q), "stage weights on roll, pitch, yaw errors (>= 0)"),
    Param("p", list(D.p), "terminal weights on roll, pitch, yaw errors (>= 0)"),
    Param("r", list(D.r), "input weights on U2, U3, U4 (> 0)"),
    Param("q_rate", list(D.q_rate), "weights on the Euler rates (>= 0; 0 in the paper)"),
    Param("u_max", list(D.u_max), "N m, bounds on |U2|, |U3|, |U4| (> 0)"),
    Param("angle_max", D.angle_max, "rad, soft bound on |roll| and |pitch|", 0.01, 1.55),
    Param("slack_weight", D.slack_weight, "penalty on violating angle_max", 1e-3, 1e9),
    Param("discretization", D.discretization, "euler (paper, eq. 35) or zoh (exact)"),
    Param("ixx", D.ixx, "kg m^2, model inertia", 1e-6, 100.0),
    Param("iyy", D.iyy, "kg m^2, model inertia", 1e-6, 100.0),
    Param("izz", D.izz, "kg m^2, model inertia", 1e-6, 100.0),
    Param("rotor_inertia", D.rotor_inertia, "kg m^2, Jr", 0.0, 1.0),
    Param("eps", D.eps, "OSQP absolute and relative tolerance", 1e-10, 1.0),
    Param("max_iter", D.max_iter, "OSQP iteration limit", 10, 1000000),
    Param("condensed", D.condensed, "answer from the condensed QP when no angle bound is "
          "active (closed form, or OSQP on the 3 Nu inputs); false: always the sparse slack QP"),
]


# What the GA may tune: the stage weights and the rate weights, roll and pitch together.
TUNING = (Gain("q", 1e3, 1e6, index=(0, 1)), Gain("q", 1e3, 1e6, index=(2,)),
          Gain("q_rate", 1.0, 3000.0, index=(0, 1)), Gain("q_rate", 1.0, 3000.0, index=(2,)))


def build(v: dict) -> MpcConfig:
    cfg = MpcConfig(
        ts=v["ts"], horizon=v["horizon"], control_horizon=v["control_horizon"],
        q=tuple(v["q"]), p=tuple(v["p"]), r=tuple(v["r"]), q_rate=tuple(v["q_rate"]),
        u_max=tuple(v["u_max"]), angle_max=v["angle_max"], slack_weight=v["slack_weight"],
        discretization=v["discretization"], ixx=v["ixx"], iyy=v["iyy"], izz=v["izz"],
        rotor_inertia=v["rotor_inertia"], eps=v["eps"], max_iter=v["max_iter"],
        condensed=v["condensed"])
    cfg.validate()
    return cfg


def make_law(v: dict) -> LpvMpc:
    """The law these values make (``build`` returns its checked configuration)."""
    return LpvMpc(build(v))


def step_time_ms(cfg, steps: int = 5) -> float:
    """Median wall time (ms) of one MPC step near hover with ``cfg``."""
    import statistics
    import time
    m = LpvMpc(cfg)
    out = []
    for k in range(steps):
        t0 = time.perf_counter()
        m.update((0.01 * k, -0.01 * k, 0.0), (0.0, 0.0, 0.0), (0.05, 0.05, 0.0), 0.0)
        out.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(out)


class MpcNode(AttitudeLoopNode):
    def __init__(self, **node_kwargs):
        super().__init__("mpc", PARAMS, build, **node_kwargs)

    def _apply(self, values: dict) -> None:
        """A change reconfigures the flying MPC (its warm start kept where it fits)."""
        cfg = build(values)
        if self.law is None:
            self.law = LpvMpc(cfg)
        else:
            self.law.configure(cfg)
        self._check_step_time(cfg)

    def _check_step_time(self, cfg) -> None:
        """Warn when one MPC step takes longer than its sample time: the attitude loop then
        cannot run at the control rate (real time misses deadlines; lockstep crawls).
        Timed on a separate instance, so the flying one's warm start is untouched."""
        ms = step_time_ms(cfg)
        if ms > 1e3 * cfg.ts:
            self.get_logger().warning(
                f"horizon {cfg.horizon} / control_horizon {cfg.control_horizon}: one MPC "
                f"step takes {ms:.1f} ms here, more than the {cfg.ts * 1e3:g} ms sample "
                f"time: the attitude loop cannot keep the control rate (real time misses "
                f"deadlines, lockstep runs {ms / (1e3 * cfg.ts):.1f}x slower than real time)")


make_node = MpcNode       # what a container builds (quad_bringup.container)


def main(args=None):
    from quad_core.node_tools import run
    raise SystemExit(run(MpcNode, args))


if __name__ == "__main__":
    main()

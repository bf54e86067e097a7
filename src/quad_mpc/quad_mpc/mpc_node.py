"""``controller`` node of quad_mpc: the attitude loop of Figure 2 (LPV-MPC on OSQP).

Inputs, paired by identical stamps: ``state`` (nav_msgs/Odometry), ``attitude_setpoint``
(geometry_msgs/QuaternionStamped) and ``rotor_speeds`` (sensor_msgs/JointState, for the
scheduling variable Omega_d). Output with the same stamp: ``torque``
(geometry_msgs/WrenchStamped, torque = (U2, U3, U4) N m).

All of MpcConfig are parameters; a change rebuilds the QP (the new problem is checked
first: Nu > Np, negative weights, ... are refused with the reason). ``~/reset``
(std_srvs/Trigger) forgets the warm start, for reproducible episodes. A solver failure is
answered with the fallback of quad_mpc.mpc and counted in /diagnostics as a fault (not as
refused input), never a crash.
"""
from __future__ import annotations


from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from quad_mpc.mpc import LpvMpc, MpcConfig
from quad_core import wire as W
from quad_core.contract import omega_d
from quad_core.node_tools import (QOS_LOCKSTEP_PUB, Gain, LockstepInputs, Param, Refusals,
                                  ReplayCache, declare)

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


def torque(law: LpvMpc, t: float, state, setpoint, omega_d) -> tuple:
    """The attitude loop's answer, as quad_core.loop_nodes.AttitudeLoopNode asks every
    attitude law for it (the in-process stack uses it the same way)."""
    return law.update(state.euler(), state.euler_rates(), setpoint, omega_d).torque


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


class MpcNode(Node):
    def __init__(self):
        super().__init__("mpc")
        self.refusals = Refusals(self)
        self.mpc = None
        declare(self, PARAMS, build, self._apply)
        self.replay = ReplayCache(self)
        self.pub = self.replay.add(self.create_publisher(WrenchStamped, "torque",
                                                         QOS_LOCKSTEP_PUB))
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.inputs = LockstepInputs(self, self.refusals, [
            ("state", Odometry, "state", W.decode_state),
            ("setpoint", QuaternionStamped, "attitude_setpoint", W.decode_attitude),
            ("rotors", JointState, "rotor_speeds", W.decode_rotors),
        ], self._on_inputs, self.replay)
        self._failures_reported = 0

    def _apply(self, values: dict) -> None:
        cfg = build(values)
        if self.mpc is None:
            self.mpc = LpvMpc(cfg)
        else:
            self.mpc.configure(cfg)
        self._check_step_time(cfg)

    def _check_step_time(self, cfg) -> None:
        """Warn when one MPC step takes longer than its sample time: the attitude loop then
        cannot run at the control rate (real time misses deadlines; lockstep crawls).
        Timed on a separate instance, so the flying one's warm start is untouched."""
        ms = step_time_ms(cfg)
        self.step_ms = ms
        if ms > 1e3 * cfg.ts:
            self.get_logger().warning(
                f"horizon {cfg.horizon} / control_horizon {cfg.control_horizon}: one MPC "
                f"step takes {ms:.1f} ms here, more than the {cfg.ts * 1e3:g} ms sample "
                f"time: the attitude loop cannot keep the control rate (real time misses "
                f"deadlines, lockstep runs {ms / (1e3 * cfg.ts):.1f}x slower than real time)")

    def _on_reset(self, request, response):
        self.mpc.reset()
        self.inputs.reset()
        response.success = True
        response.message = "warm start cleared"
        return response

    def _on_inputs(self, stamp: int, m: dict) -> None:
        st = m["state"]
        res = self.mpc.update(st.euler(), st.euler_rates(), m["setpoint"],
                              omega_d(m["rotors"]))
        if res.status != "solved" and self.mpc.failures > self._failures_reported:
            self._failures_reported = self.mpc.failures
            self.refusals.fault(f"OSQP did not solve: {res.status}")
        self.inputs.publish((self.pub, W.encode_wrench(stamp, torque=res.torque)))


def main(args=None):
    from quad_core.node_tools import run
    raise SystemExit(run(MpcNode, args))


if __name__ == "__main__":
    main()

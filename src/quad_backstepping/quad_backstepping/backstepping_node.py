"""``controller`` node of quad_backstepping: the position loop of Figure 2.

Inputs: ``state`` (nav_msgs/Odometry) and ``reference`` (MultiDOFJointTrajectory), paired
by identical stamps. Outputs, with the same stamp: ``attitude_setpoint``
(geometry_msgs/QuaternionStamped: phi_d, theta_d, psi_d) and ``thrust``
(geometry_msgs/WrenchStamped, force.z = U1). Gains k1..k6 and the limits are parameters
(``ros2 param set /backstepping k1 20.0``); a gain <= 0 is refused with the reason.
"""
from __future__ import annotations

import math

from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_backstepping.backstepping import (PAPER_GAINS, BacksteppingController,
                                            BacksteppingLimits, validate_gains)
from quad_sim import messages as M
from quad_sim.node_tools import QOS_LOCKSTEP, QOS_PUB, Param, Refusals, StampSync, declare

GAIN_DOC = {1: "z position", 2: "z velocity", 3: "x position", 4: "x velocity",
            5: "y position", 6: "y velocity"}

PARAMS = [Param(f"k{i}", float(PAPER_GAINS[i - 1]),
                f"backstepping gain k{i} ({GAIN_DOC[i]} error), 1/s, must be > 0",
                0.0, 1000.0) for i in range(1, 7)] + [
    Param("mass", 1.8, "kg, vehicle mass the controller assumes", 0.01, 1000.0),
    Param("gravity", 9.81, "m/s^2", 0.1, 100.0),
    Param("max_tilt_deg", 35.0, "deg, tilt limit of the commanded attitude", 1.0, 89.0),
    Param("max_thrust", 33.9, "N, thrust limit (0.9 of the rotors' maximum)", 0.01, 1e4),
    Param("min_vertical_accel", 0.5, "m/s^2, lower bound on the commanded A_z", 0.01, 100.0),
]


def build(v: dict) -> BacksteppingController:
    gains = validate_gains([v[f"k{i}"] for i in range(1, 7)])
    limits = BacksteppingLimits(max_tilt=math.radians(v["max_tilt_deg"]),
                                max_thrust=v["max_thrust"],
                                min_vertical_accel=v["min_vertical_accel"])
    return BacksteppingController(v["mass"], v["gravity"], gains, limits)


class BacksteppingNode(Node):
    def __init__(self):
        super().__init__("backstepping")
        self.refusals = Refusals(self)
        self.ctrl = None
        declare(self, PARAMS, build, self._apply)
        self.pub_att = self.create_publisher(QuaternionStamped, "attitude_setpoint",
                                             QOS_PUB)
        self.pub_thrust = self.create_publisher(WrenchStamped, "thrust", QOS_PUB)
        self.create_subscription(Odometry, "state", self._on_state, QOS_LOCKSTEP)
        self.create_subscription(MultiDOFJointTrajectory, "reference", self._on_ref,
                                 QOS_LOCKSTEP)
        self.sync = StampSync(("state", "reference"), self._on_pair)
        self._last = None
        self.saturations = 0

    def _apply(self, values: dict) -> None:
        self.ctrl = build(values)

    def _offer(self, key, msg, value) -> None:
        stamp = M.stamp_ns(msg.header.stamp)
        if self.sync.add(key, stamp, value) == "stale" and self._last is not None \
                and stamp == self.sync.last_fired:
            # The plant re-sent a tick we answered: the answer may have been lost.
            for pub, out in zip((self.pub_att, self.pub_thrust), self._last):
                pub.publish(out)

    def _on_state(self, msg: Odometry) -> None:
        st, why = M.state_from_msg(msg)
        if why:
            self.refusals.refuse(why)
            return
        self._offer("state", msg, st)

    def _on_ref(self, msg: MultiDOFJointTrajectory) -> None:
        ref, why = M.reference_from_msg(msg)
        if why:
            self.refusals.refuse(why)
            return
        self._offer("reference", msg, ref)

    def _on_pair(self, stamp: int, m: dict) -> None:
        cmd = self.ctrl.update(m["state"], m["reference"])
        if cmd.saturated:
            self.saturations += 1
        t = stamp * 1e-9
        cmd.t = t
        att = M.attitude_to_msg(cmd)
        thr = M.wrench_to_msg(t, force=(0.0, 0.0, cmd.thrust))
        att.header.stamp = thr.header.stamp = M.ns_to_stamp(stamp)
        self._last = (att, thr)
        self.pub_att.publish(att)
        self.pub_thrust.publish(thr)


def main(args=None):
    from quad_sim.node_tools import run
    raise SystemExit(run(BacksteppingNode, args))


if __name__ == "__main__":
    main()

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
from quad_core import wire as W
from quad_core.node_tools import (QOS_LOCKSTEP_PUB, LockstepInputs, Param, Refusals,
                                 ReplayCache, declare)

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
        self.replay = ReplayCache(self)
        self.pub_att = self.replay.add(self.create_publisher(
            QuaternionStamped, "attitude_setpoint", QOS_LOCKSTEP_PUB))
        self.pub_thrust = self.replay.add(self.create_publisher(WrenchStamped, "thrust",
                                                                QOS_LOCKSTEP_PUB))
        self.inputs = LockstepInputs(self, self.refusals, [
            ("state", Odometry, "state", W.decode_state),
            ("reference", MultiDOFJointTrajectory, "reference", W.decode_reference),
        ], self._on_pair, self.replay)

    def _apply(self, values: dict) -> None:
        self.ctrl = build(values)

    def _on_pair(self, stamp: int, m: dict) -> None:
        cmd = self.ctrl.update(m["state"], m["reference"])
        # Serialized directly (quad_core.wire): the messages of messages.attitude_to_msg and
        # wrench_to_msg, without building them.
        att = W.encode_attitude(stamp, cmd.roll, cmd.pitch, cmd.yaw)
        thr = W.encode_wrench(stamp, force=(0.0, 0.0, cmd.thrust))
        self.inputs.publish((self.pub_att, att), (self.pub_thrust, thr))


def main(args=None):
    from quad_core.node_tools import run
    raise SystemExit(run(BacksteppingNode, args))


if __name__ == "__main__":
    main()

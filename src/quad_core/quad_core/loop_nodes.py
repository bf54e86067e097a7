"""The two controller roles of the graph as nodes: a position loop and an attitude loop.

A law package registers a quad_core.contract.Loop: its parameters dataclass (whose fields
are the declared parameters) and a ``build(params)`` that checks them and returns the law;
these classes do the rest the same way for every law:

- position loop: ``state`` (nav_msgs/Odometry) + ``reference``
  (trajectory_msgs/MultiDOFJointTrajectory), paired by identical stamps ->
  ``attitude_setpoint`` (geometry_msgs/QuaternionStamped) + ``thrust``
  (geometry_msgs/WrenchStamped, force.z = U1), with the same stamp;
- attitude loop: ``state`` + ``attitude_setpoint`` + ``rotor_speeds``
  (sensor_msgs/JointState) -> ``torque`` (geometry_msgs/WrenchStamped, torque = U2..U4).

Both answer ``~/reset`` (std_srvs/Trigger: clear the law's memory -- integrators, rate
estimates, warm starts -- for reproducible episodes), count refused input in
/diagnostics, and keep their answers for recorders' replays (quad_core.replay).
A parameter change rebuilds the law after ``build`` accepted the whole new set (and logs
the loop's ``advice`` on the new set, if it has any).

A law is given the time since the first step it answered since its start or its last
reset, not the stamp's absolute time: laws use only differences of it, and counted from
the episode's start their arithmetic does not depend on when the episode began on a
long-lived graph (a tuner's or a campaign's worker flies episode after episode, each
stamped after the last), so an episode flies to the same bits on a fresh graph and a
reused one. A graph's first episode starts at 0, where nothing changes.
"""
from __future__ import annotations

from dataclasses import replace

from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_core import wire as W
from quad_core.contract import POSITION_LOOP, Loop, omega_d
from quad_core.declare import declare
from quad_core.lockstep_inputs import LockstepInputs
from quad_core.params import declared, from_values
from quad_core.qos import QOS_LOCKSTEP_PUB
from quad_core.refusals import Refusals
from quad_core.replay import ReplayCache


class _LoopNode(Node):
    def __init__(self, lp: Loop, **node_kwargs):
        """``node_kwargs``: rclpy Node's (context, cli_args, ...), e.g. a container's."""
        super().__init__(lp.node, **node_kwargs)
        self.loop = lp
        self.refusals = Refusals(self)
        self.law = None
        declare(self, declared(lp.params), lp.law, self._apply)
        self.replay = ReplayCache(self)
        self.first_ns = None        # the stamp of the first step since the start or a reset
        self.create_service(Trigger, "~/reset", self._on_reset)

    def since_first(self, stamp: int) -> int:
        """ns from the first step since the start or the last reset to ``stamp``."""
        if self.first_ns is None:
            self.first_ns = stamp
        return stamp - self.first_ns

    def _apply(self, values: dict) -> None:
        params = from_values(self.loop.params, values)
        self.law = self.loop.build(params)
        advice = self.loop.advice(params) if self.loop.advice is not None else ""
        if advice:
            self.get_logger().warning(advice)

    def _on_reset(self, request, response):
        reset = getattr(self.law, "reset", None)
        if reset is not None:
            reset()
        self.inputs.reset()
        self.first_ns = None
        response.success = True
        response.message = "state cleared" if reset is not None else "stateless"
        return response


class PositionLoopNode(_LoopNode):
    """The loop's ``build`` returns a law with ``update(VehicleState, Reference) ->
    AttitudeCommand`` (and optionally ``reset()``)."""

    def __init__(self, lp: Loop, **node_kwargs):
        super().__init__(lp, **node_kwargs)
        self.pub_att = self.replay.add(self.create_publisher(
            QuaternionStamped, "attitude_setpoint", QOS_LOCKSTEP_PUB))
        self.pub_thrust = self.replay.add(self.create_publisher(WrenchStamped, "thrust",
                                                                QOS_LOCKSTEP_PUB))
        self.inputs = LockstepInputs(self, self.refusals, [
            ("state", Odometry, "state", W.decode_state),
            ("reference", MultiDOFJointTrajectory, "reference", W.decode_reference),
        ], self._on_pair, self.replay)

    def _on_pair(self, stamp: int, m: dict) -> None:
        t = W.seconds(self.since_first(stamp))
        cmd = self.law.update(replace(m["state"], t=t), replace(m["reference"], t=t))
        att = W.encode_attitude(stamp, cmd.roll, cmd.pitch, cmd.yaw)
        thr = W.encode_wrench(stamp, force=(0.0, 0.0, cmd.thrust))
        self.inputs.publish((self.pub_att, att), (self.pub_thrust, thr))


class AttitudeLoopNode(_LoopNode):
    """The loop's ``build`` returns a law with ``torque(t, state, setpoint, omega_d) -> (U2,
    U3, U4)``: t the step's time (s), state the VehicleState, setpoint the desired (roll,
    pitch, yaw), omega_d the residual rotor speed of eq. (11). A law whose counter
    ``failures`` grows (a solver that fell back) has it counted in /diagnostics as a fault,
    with its ``failure_reason``, not as refused input."""

    def __init__(self, lp: Loop, **node_kwargs):
        super().__init__(lp, **node_kwargs)            # its _apply sets _failures
        self.pub = self.replay.add(self.create_publisher(WrenchStamped, "torque",
                                                         QOS_LOCKSTEP_PUB))
        self.inputs = LockstepInputs(self, self.refusals, [
            ("state", Odometry, "state", W.decode_state),
            ("setpoint", QuaternionStamped, "attitude_setpoint", W.decode_attitude),
            ("rotors", JointState, "rotor_speeds", W.decode_rotors),
        ], self._on_inputs, self.replay)

    def _apply(self, values: dict) -> None:
        super()._apply(values)
        self._failures = 0              # a new law counts its failures from 0

    def _on_inputs(self, stamp: int, m: dict) -> None:
        t = self.since_first(stamp) * 1e-9
        tau = self.law.torque(t, m["state"], m["setpoint"], omega_d(m["rotors"]))
        failures = getattr(self.law, "failures", 0)     # a law with a solver that can fail
        if failures > self._failures:
            self._failures = failures
            self.refusals.fault(self.law.failure_reason)
        self.inputs.publish((self.pub, W.encode_wrench(stamp, torque=tuple(tau))))


def loop_factory(lp: Loop):
    """``make_node(**node_kwargs)`` of loop ``lp``'s node (what ``ros2 run`` and a
    container build): the role's node class, named as ``lp`` says."""
    cls = PositionLoopNode if lp.role == POSITION_LOOP else AttitudeLoopNode

    def make_node(**node_kwargs):
        return cls(lp, **node_kwargs)
    return make_node


def loop_main(lp: Loop):
    """The ``main`` (console script) of loop ``lp``'s node: :func:`loop_factory`'s node
    under node_tools.run."""
    from quad_core.node_tools import run
    make_node = loop_factory(lp)

    def main(args=None):
        raise SystemExit(run(make_node, args))
    return main

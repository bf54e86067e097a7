"""``reference`` node: publishes the reference trajectory, stamped on the plant's time.

On each ``episode_time`` tick (sensor_msgs/TimeReference from the plant) it samples the
trajectory at t - episode_start and publishes ``reference``
(trajectory_msgs/MultiDOFJointTrajectory, see quad_core.messages) with the tick's stamp.
A repeated tick gets the same answer again (the plant re-sends unanswered ticks).
All numbers of the trajectory are parameters; a change applies from the next tick.
"""
from __future__ import annotations

import math

from nav_msgs.msg import Path
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import TimeReference
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_core import messages as M
from quad_core import wire as W
from quad_core.contract import WORLD_FRAME
from quad_core.declare import declare
from quad_core.params import Param
from quad_core.qos import QOS_LATCHED, QOS_LOCKSTEP, QOS_LOCKSTEP_PUB
from quad_core.refusals import Refusals
from quad_core.replay import ReplayCache
from quad_core.source_guard import guarded_subscription
from quad_core.step_clock import StepClock
from quad_trajectory.trajectories import KINDS, make_trajectory

PARAMS = [
    Param("trajectory", "paper_helix", f"one of {', '.join(sorted(KINDS))}"),
    Param("radius", 2.0, "m, helix/circle radius", 0.0, 1e4),
    Param("period", 20.0, "s, time of one lap", 1e-3, 1e6),
    Param("climb_rate", 0.05, "m/s, helix vertical speed", -100.0, 100.0),
    Param("center", [0.0, 0.0], "m, (x, y) of the helix/circle/figure-eight centre"),
    Param("z0", 2.0, "m, starting altitude of helix/circle/figure-eight", -1e4, 1e4),
    Param("yaw", 0.0, "rad, constant reference yaw", -math.pi, math.pi),
    Param("amplitude_x", 2.0, "m, figure-eight x amplitude", 0.0, 1e4),
    Param("amplitude_y", 2.0, "m, figure-eight y amplitude", 0.0, 1e4),
    Param("position", [0.0, 0.0, 2.0], "m, hover position"),
    Param("step_position", [0.0, 0.0, 2.0], "m, hover position after step_time"),
    Param("step_time", 0.0, "s, time of the hover step", 0.0, 1e6),
]

FIELDS = {
    "paper_helix": ("radius", "period", "climb_rate", "center", "z0", "yaw"),
    "circle": ("radius", "period", "center", "z0", "yaw"),
    "figure_eight": ("amplitude_x", "amplitude_y", "period", "center", "z0", "yaw"),
    "hover": ("position", "step_position", "step_time", "yaw"),
}


def build(values: dict):
    kind = values["trajectory"]
    if kind not in FIELDS:
        raise ValueError(f"trajectory must be one of {sorted(FIELDS)}, got {kind!r}")
    for name in ("center",):
        if len(values[name]) != 2:
            raise ValueError(f"{name} needs 2 numbers, got {list(values[name])}")
    for name in ("position", "step_position"):
        if len(values[name]) != 3:
            raise ValueError(f"{name} needs 3 numbers, got {list(values[name])}")
    return make_trajectory(kind, **{k: (values[k] if isinstance(values[k], (int, float, str))
                                        else tuple(values[k])) for k in FIELDS[kind]})


class TrajectoryNode(Node):
    def __init__(self, **node_kwargs):
        """``node_kwargs``: rclpy Node's (context, cli_args, ...), e.g. a container's."""
        super().__init__("reference", **node_kwargs)
        self.refusals = Refusals(self)
        self.traj = None
        declare(self, PARAMS, build, self._apply)
        self.replay = ReplayCache(self)
        # Its clock follows the ticks it takes (quad_core.step_clock: no /clock delivery).
        self.clock = StepClock(self)
        self.pub = self.replay.add(self.create_publisher(MultiDOFJointTrajectory, "reference",
                                                         QOS_LOCKSTEP_PUB))
        self.pub_path = self.create_publisher(Path, "reference_path", QOS_LATCHED)
        # Raw in, raw out (quad_core.wire): no message objects on the lockstep path.
        guarded_subscription(self, TimeReference, "episode_time", self._on_tick, QOS_LOCKSTEP,
                             self.refusals, raw=True)

    def _apply(self, values: dict) -> None:
        self.traj = build(values)
        self._path_published = False

    def _publish_path(self, t0: float, stamp) -> None:
        """The reference as a nav_msgs/Path over its first 200 s, for RViz/Foxglove."""
        path = Path()
        path.header.stamp = stamp
        path.header.frame_id = WORLD_FRAME
        for i in range(401):
            r = self.traj.sample(i * 0.5)
            ps = PoseStamped()
            ps.header.frame_id = WORLD_FRAME
            ps.header.stamp = M.to_stamp(t0 + i * 0.5)
            ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = r.position
            ps.pose.orientation.w = 1.0
            path.poses.append(ps)
        self.pub_path.publish(path)
        self._path_published = True

    def _on_tick(self, data: bytes) -> None:
        stamp_ns, tick, why = W.decode_time_reference(data)
        if why:
            self.refusals.refuse(why)
            return
        (sec, nanosec), start_ns = tick
        t = sec + nanosec * 1e-9
        # Episode time from integer nanoseconds: the same for every episode, wherever the
        # episode sits on the monotonic clock (float seconds would differ in the last bits).
        tau = (stamp_ns - start_ns) * 1e-9
        if not (math.isfinite(tau) and tau >= -1e-9):
            self.refusals.refuse("episode_time: tick before its episode start")
            return
        self.clock.reached(stamp_ns)
        ref = self.traj.sample(max(0.0, tau))
        ref.t = t
        # The tick's own stamp; kept for a recorder's replay requests.
        self.replay.publish(self.pub, stamp_ns, W.encode_reference(sec, nanosec, ref))
        if not self._path_published:
            t0 = start_ns // 1_000_000_000 + (start_ns % 1_000_000_000) * 1e-9  # from_stamp
            self._publish_path(t0, M.ns_to_stamp(stamp_ns))


make_node = TrajectoryNode    # what a container builds (quad_bringup.container)


def main(args=None):
    from quad_core.node_tools import run
    raise SystemExit(run(TrajectoryNode, args))


if __name__ == "__main__":
    main()

"""``estimator`` node: the plant's sensors in, the estimated ``state`` out (docs/estimator.md).

Lockstep: each step's ``imu`` (sensor_msgs/Imu) and ``episode_time`` (its start) are paired
by stamp; on the steps where the pose source delivers a frame (every ``pose_period`` from
the episode's start, acquired ``pose_latency`` before) the step also waits for that
``pose`` (geometry_msgs/PoseWithCovarianceStamped, stamped with the acquisition time). The
filter (quad_estimator.fusion) then gives ``state`` (nav_msgs/Odometry in world, twist in
base_link, with its covariance) for the controllers, stamped with the step. Input the
filter gates is counted in /diagnostics as refused; the filter's health (its standard
deviations, the last NIS) goes there too, and a filter that is not healthy is a fault.
``pose_period``, ``pose_latency`` and ``control_period`` are the plant's (the launcher
gives both the same).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, TimeReference
from std_srvs.srv import Trigger

from quad_core import messages as M
from quad_core import wire as W
from quad_core.contract import ESTIMATOR
from quad_core.declare import declare
from quad_core.lockstep_inputs import LockstepInputs
from quad_core.params import Param
from quad_core.qos import QOS_LOCKSTEP, QOS_LOCKSTEP_PUB
from quad_core.refusals import Refusals
from quad_core.replay import ReplayCache
from quad_core.source_guard import guarded_subscription
from quad_estimator.eskf import BG, P, TH, V, quat_matrix
from quad_estimator.fusion import NIS_GATE, DelayedFusion, FilterSettings
from quad_estimator.observer import state_of
from quad_sim.sensors import ICM42688P, PRIMEX13

PARAMS = [
    Param("control_period", 0.01, "s, the plant's control period", 1e-4, 1.0, read_only=True),
    Param("pose_period", PRIMEX13.period, "s between pose frames (the plant's)", 1e-4, 10.0),
    Param("pose_latency", PRIMEX13.latency, "s from a pose's acquisition to its delivery "
          "(the plant's)", 0.0, 10.0),
    Param("gravity", 9.81, "m/s^2", 0.1, 100.0),
    Param("nis_gate", NIS_GATE, "a pose whose normalised innovation squared (chi-square, 6 "
          "dof) exceeds this is refused", 1.0, 1e6),
    Param("health_period", 1.0, "s of simulated time between filter-health reports on "
          "/diagnostics", 0.01, 3600.0),
]


def build(v: dict) -> FilterSettings:
    """The filter's settings (ICM-42688-P and PrimeX 13 noise); ValueError if they do not
    fit (the pose schedule must be whole control periods)."""
    mocap = replace(PRIMEX13, period=v["pose_period"], latency=v["pose_latency"])
    mocap.validate(v["control_period"])
    s = FilterSettings.from_specs(ICM42688P, mocap, v["gravity"], gate=v["nis_gate"])
    s.validate()
    return s


def _decode(msg_type, key, convert):
    def decode(data):
        try:
            stamp, value = convert(deserialize_message(data, msg_type))
        except Exception:                 # noqa: BLE001 - any broken payload is refused
            return None, None, f"{key}: malformed message"
        return stamp, value, None
    return decode


def covariances(est, R: np.ndarray, gyro_var: float) -> tuple:
    """(pose, twist) 6x6 covariances of Odometry from the filter's P: the attitude error
    is body-frame (rotation about world axes = R dtheta); the twist is in base_link."""
    Pm = est.P
    pose = np.zeros((6, 6))
    pose[:3, :3] = Pm[P, P]
    pose[:3, 3:] = Pm[P, TH] @ R.T
    pose[3:, :3] = pose[:3, 3:].T
    pose[3:, 3:] = R @ Pm[TH, TH] @ R.T
    twist = np.zeros((6, 6))
    twist[:3, :3] = R.T @ Pm[V, V] @ R
    twist[3:, 3:] = Pm[BG, BG] + gyro_var * np.eye(3)
    return pose, twist


class EstimatorNode(Node):
    def __init__(self, **node_kwargs):
        """``node_kwargs``: rclpy Node's (context, cli_args, ...), e.g. a container's."""
        super().__init__(ESTIMATOR, **node_kwargs)
        self.refusals = Refusals(self)
        self.settings = None
        self.values = declare(self, PARAMS, build, self._apply)
        self.replay = ReplayCache(self)
        self.pub = self.replay.add(self.create_publisher(Odometry, "state", QOS_LOCKSTEP_PUB))
        self.inputs = LockstepInputs(self, self.refusals, [
            ("imu", Imu, "imu", _decode(Imu, "imu", M.imu_from_msg)),
            ("episode", TimeReference, "episode_time", W.decode_time_reference),
        ], self._on_step, self.replay)
        self._pose_decode = _decode(PoseWithCovarianceStamped, "pose", M.pose_from_msg)
        guarded_subscription(self, PoseWithCovarianceStamped, "pose", self._on_pose,
                             QOS_LOCKSTEP, self.refusals, raw=True)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self._new_filter()

    def _apply(self, values: dict) -> None:
        self.settings = build(values)
        self.values = values

    def _new_filter(self) -> None:
        v = self.values
        self.fusion = DelayedFusion(self.settings, v["control_period"])
        self.start_ns = None
        self.poses: dict = {}         # acquisition stamp -> (position, quat)
        self.waiting = None           # (stamp, inputs) of a step waiting for its pose
        self.reported: dict = {}
        self.next_health_ns = 0
        self.healthy = True

    def _on_reset(self, request, response):
        self._new_filter()
        self.inputs.reset()
        response.success, response.message = True, "filter cleared"
        return response

    def _on_pose(self, data: bytes) -> None:
        stamp, value, why = self._pose_decode(data)
        if why:
            self.refusals.refuse(why)
            return
        self.poses[stamp] = value
        w = self.waiting
        if w is not None and w[0] - round(self.values["pose_latency"] * 1e9) == stamp:
            self.waiting = None
            self._run(*w)

    def _on_step(self, stamp: int, m: dict) -> None:
        start = m["episode"][1]
        if start != self.start_ns:
            self._new_filter()
            self.start_ns = start
        if (stamp - start) % round(self.values["pose_period"] * 1e9) == 0:
            if stamp - round(self.values["pose_latency"] * 1e9) not in self.poses:
                self.waiting = (stamp, m)
                return
        self._run(stamp, m)

    def _run(self, stamp: int, m: dict) -> None:
        acq = stamp - round(self.values["pose_latency"] * 1e9)
        due = (stamp - self.start_ns) % round(self.values["pose_period"] * 1e9) == 0
        pose = self.poses.pop(acq, None) if due else None
        for k in [k for k in self.poses if k < acq]:
            del self.poses[k]
        gyro, accel = m["imu"]
        est = self.fusion.step(stamp, gyro, accel,
                               None if pose is None else (acq, pose[0], pose[1]))
        self._count()
        s = state_of(est, stamp * 1e-9)
        gyro_var = self.settings.gyro_noise_density ** 2 / self.values["control_period"]
        pose_cov, twist_cov = covariances(est, quat_matrix(est.x.q), gyro_var)
        out = serialize_message(M.estimate_to_msg(stamp, s, pose_cov, twist_cov))
        self.inputs.publish((self.pub, out))
        if stamp >= self.next_health_ns:
            self.next_health_ns = stamp + round(self.values["health_period"] * 1e9)
            self._report_health()

    def _count(self) -> None:
        for reason, n in self.fusion.counts.items():
            for _ in range(n - self.reported.get(reason, 0)):
                self.refusals.refuse(reason)
            self.reported[reason] = n

    def _report_health(self) -> None:
        ok, message, figs = self.fusion.health()
        if not ok and self.healthy:
            self.refusals.fault(f"filter not healthy: {message}")
        self.healthy = ok
        figs["filter"] = message
        self.refusals.publish(extra=figs)


make_node = EstimatorNode     # what a container builds (quad_bringup.container)


def main(args=None):
    from quad_core.node_tools import run
    raise SystemExit(run(EstimatorNode, args))


if __name__ == "__main__":
    main()

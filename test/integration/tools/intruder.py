"""A foreign node in a flying graph's domain: it listens to ``state`` and publishes
well-formed, plausible ``state``, ``reference``, ``thrust`` and ``torque`` messages (and
the sensors' ``imu`` and ``pose`` when asked) at the current and the next step's stamps
for ``--seconds`` s, then exits (exit 0).

    python intruder.py --seconds 2 [--topics state,reference,thrust,torque,imu,pose]
                       [--future S]

``--future S`` stamps its messages S seconds ahead of the flight instead. ``--after S``
waits for the flight to reach S s first, and makes its publishers only then: started
before the flight (``--ready-file`` appears once it listens), it intrudes mid-flight
however fast the flight goes."""
from __future__ import annotations

import argparse
import time

import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu, TimeReference
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_core import messages as M
from quad_core import wire as W
from quad_core.qos import QOS_LOCKSTEP, QOS_LOCKSTEP_PUB
from quad_core.types import Reference, VehicleState


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--topics", default="state,reference,thrust,torque")
    ap.add_argument("--future", type=float, default=0.0)
    ap.add_argument("--name", default="intruder")
    ap.add_argument("--listen", choices=("state", "episode_time"), default="state",
                    help="the flight's topic whose stamps it follows (episode_time: the "
                    "plant's, whoever publishes state)")
    ap.add_argument("--max-wait", type=float, default=60.0,
                    help="s to wait for the flight's state before giving up (exit 3)")
    ap.add_argument("--after", type=float, default=None,
                    help="s of the flight to wait for before publishing (publishers made then)")
    ap.add_argument("--ready-file", default=None,
                    help="a file made once its subscription exists")
    ap.add_argument("--garbage", action="store_true",
                    help="malformed bytes instead: truncated, random, odd encapsulation")
    a = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node(a.name)
    topics = a.topics.split(",")
    types = {"state": Odometry, "reference": MultiDOFJointTrajectory,
             "thrust": WrenchStamped, "torque": WrenchStamped, "imu": Imu,
             "pose": PoseWithCovarianceStamped}
    def publishers():
        return {t: node.create_publisher(types[t], t, QOS_LOCKSTEP_PUB) for t in topics}
    pubs = publishers() if a.after is None else None
    latest = [None]
    listen_type, decode = {"state": (Odometry, W.decode_state),
                           "episode_time": (TimeReference, W.decode_time_reference)}[a.listen]
    node.create_subscription(listen_type, a.listen, lambda b: latest.__setitem__(
        0, decode(b)[0]), QOS_LOCKSTEP, raw=True)
    if a.ready_file:
        open(a.ready_file, "w").close()
    t_end = None
    started = time.monotonic()
    sent = 0
    import random
    rng = random.Random(7)
    from rclpy.executors import ExternalShutdownException
    while rclpy.ok():
        try:
            rclpy.spin_once(node, timeout_sec=0.002)
        except (ExternalShutdownException, KeyboardInterrupt):
            break
        if latest[0] is None:
            if time.monotonic() - started > a.max_wait:
                seen = {n: node.count_publishers(n) for n, _ in node.get_topic_names_and_types()}
                print(f"intruder: no {a.listen} within {a.max_wait} s (publishers seen: "
                      f"{seen})")
                return 3
            continue
        if pubs is None:
            if latest[0] < a.after * 1e9:
                continue
            pubs = publishers()
        t_end = t_end or time.monotonic() + a.seconds
        if time.monotonic() > t_end:
            break
        for k in (0, 1):
            ns = latest[0] + k * 10_000_000 + int(a.future * 1e9)
            t = ns * 1e-9
            out = {"state": lambda: W.encode_state(ns, VehicleState(t, (5.0, -3.0, 1.0))),
                   "reference": lambda: W.encode_reference(
                       ns // 1_000_000_000, ns % 1_000_000_000,
                       Reference(t, (-4.0, 4.0, 6.0))),
                   "thrust": lambda: W.encode_wrench(ns, force=(0.0, 0.0, 30.0)),
                   "torque": lambda: W.encode_wrench(ns, torque=(0.2, -0.2, 0.1)),
                   "imu": lambda: serialize_message(M.imu_to_msg(
                       ns, (0.5, -0.5, 0.2), (1.0, 2.0, 9.0), 1e-4, 1e-3)),
                   # a frame as the plant's would be stamped: at its acquisition time
                   "pose": lambda: serialize_message(M.pose_to_cov_msg(
                       ns - 20_000_000, (5.0, -3.0, 1.0), (1.0, 0.0, 0.0, 0.0), 1e-8, 1e-6))}
            for tp in topics:
                data = out[tp]()
                if a.garbage:
                    data = [data[: len(data) // 2], bytes(rng.randrange(256) for _ in
                                                          range(len(data))),
                            b"\x00\x07\x00\x00" + data[4:]][sent % 3]
                pubs[tp].publish(data)
                sent += 1
    print(f"intruder: sent {sent} messages")
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

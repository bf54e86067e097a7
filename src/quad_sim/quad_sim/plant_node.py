"""``plant`` node: simulates the vehicle and owns time (publishes /clock).

Lockstep mode (default): the plant publishes the tick for time t_k (/clock, state,
rotor_speeds), waits until the thrust and torque stamped t_k have arrived, holds them for
one control period while it integrates, and publishes the next tick. ``episode_time`` for
t_(k+1) goes out right after the state of t_k (the next time is known by then), so the
trajectory computes the next reference while the controllers compute the commands: it is
off the step's critical path. A flight is therefore the same whatever the machine's load.
If the commands do not arrive the tick is sent again every ``resend_period`` s (covers
discovery races at start); after ``command_timeout`` s the episode ends with status
``command_timeout``: it never hangs.

The record is part of the lockstep: with ``record_window`` > 0 the plant never runs more
than that many steps ahead of the recorder's acknowledgement on ``record_ack``, and every
lockstep message it publishes is kept (quad_core.replay.ReplayCache) so that a recorder
can ask for a step it missed. Only the graph's own publishers drive a flight: a topic with a
second publisher is refused by every node (quad_core.source_guard.SourceGuard); while the
plant sees one on any lockstep topic, and ``foreign_grace`` s after, it does not step (and
does not time out), then sends the step again so that every node gets it from the graph's
own publishers.
Every rule of this protocol is quad_core.lockstep's (ROS-free, tested without DDS); this
node carries out its decisions.

Real-time mode: a wall-clock timer steps the plant with the latest commands, each a step
of the episode at most ``command_window`` s old (deadline figures in ``status``). When thrust
or torque has not come for ``failsafe_timeout`` s (a controller died or hangs), the onboard
failsafe (quad_sim.failsafe) levels the vehicle, holds altitude 1 s, then descends at
0.5 m/s; normal control resumes as soon as both commands flow again. The status says so.
The commands' stamp checks are quad_core.lockstep's too (quad_sim.realtime).

Services: ``~/reset`` (std_srvs/Trigger) ends the episode and starts a new one from the
initial-state parameters (vehicle and disturbance parameters take effect there too);
/clock keeps increasing across episodes. Status: ``status`` (diagnostic_msgs/
DiagnosticStatus, latched) names the outcome (quad_sim.plant.Outcome) of each episode.

Visualisation: every ``viz_period`` s of simulated time (0: never) the plant publishes the
flown path (``path``, nav_msgs/Path, the last ``path_length`` true poses) and the vehicle
(``markers``, visualization_msgs/MarkerArray: arms, rotors, the latest reference point), both
in ``world`` for RViz/Foxglove. Off the per-step path: one comparison per step; the
reference is taken raw and decoded only when drawn.
"""
from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, TimeReference
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from quad_core import contract as C
from quad_core import lockstep as L
from quad_core import messages as M
from quad_sim import sensors, viz
from quad_core import wire as W
from quad_sim.failsafe import Failsafe
from quad_core.declare import declare
from quad_core.params import Param
from quad_core.qos import QOS_LATCHED, QOS_LOCKSTEP, QOS_LOCKSTEP_PUB, QOS_PUB, STEADY
from quad_core.refusals import Refusals
from quad_core.replay import ReplayCache
from quad_core.source_guard import guarded_subscription
from quad_sim.plant import Disturbances, Outcome, Plant
from quad_sim.realtime import RealtimeInputs
from quad_sim.vehicle import PRESETS

# The reference for the markers: the latest one is enough, no acknowledgements needed.
QOS_VIZ_INPUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.BEST_EFFORT)

PARAMS = [
    Param("mode", "lockstep", "lockstep (deterministic, waits for commands) or realtime",
          read_only=True),
    Param("control_period", 0.01, "s, one control step (inputs held over it)", 1e-4, 1.0,
          read_only=True),
    Param("duration", 200.0, "s of simulated time per episode; 0 = no end", 0.0, 1e6),
    Param("command_timeout", 5.0, "s (wall) to wait for a step's commands", 0.05, 3600.0),
    Param("resend_period", 0.25, "s (wall) between re-sends of an unanswered tick",
          0.01, 60.0),
    Param("startup_timeout", 60.0, "s (wall) to wait for the controllers to appear",
          0.1, 3600.0, read_only=True),
    Param("autostart", True, "start the first episode as soon as the controllers are there; "
          "false: wait for ~/reset (the launcher and the tuner start it when their recorders "
          "are connected)", read_only=True),
    Param("failsafe_timeout", 0.5, "s (wall), real-time mode: controller silence after which "
          "the onboard failsafe levels the vehicle, holds 1 s, then descends at 0.5 m/s",
          0.01, 60.0),
    Param("record_window", 0, "steps the plant may run ahead of the recorder's "
          "acknowledgement on record_ack (the launcher's recorder: every step reaches the "
          "run folder however loaded the machine); 0 = no recorder to wait for", 0, 900,
          read_only=True),
    Param("record_timeout", 60.0, "s (wall) to wait for the recorder before the episode ends "
          "as record_timeout", 0.1, 3600.0),
    Param("command_window", 0.25, "s, real-time mode: a command is taken only when its "
          "stamp is within this window before the plant's time (the state it answers)",
          0.001, 10.0),
    Param("foreign_grace", 0.5, "s (wall), lockstep: after the last foreign publisher has "
          "gone, the flight stays held this long (every participant drops it from "
          "discovery at its own moment), then the step is sent again", 0.0, 60.0),
    Param("min_subscribers", 2, "subscribers of state to wait for before the first tick "
          "(the two controllers; the launcher adds its recorder)", 0, 100, read_only=True),
    Param("vehicle", "paper", "vehicle preset: paper (Table 1) or realistic (d = 6e-7)"),
    Param("frame", "plus", "rotor layout: plus (paper, eq. 10) or x"),
    Param("mass_scale", 1.0, "true mass / nominal mass (model mismatch)", 0.1, 10.0),
    Param("inertia_scale", 1.0, "true inertia / nominal inertia (model mismatch)", 0.1, 10.0),
    Param("omega_max", 500.0, "rad/s, rotor speed limit", 1.0, 1e4),
    Param("motor_time_constant", 0.0, "s, first-order rotor lag; 0 = off", 0.0, 1.0),
    Param("linear_drag", 0.0, "N s/m, translational drag; 0 = off", 0.0, 100.0),
    Param("max_substep", 0.0025, "s, longest RK4 sub-step (with motor lag also <= "
          "motor_time_constant / 20)", 1e-5, 0.01),
    Param("initial_position", [0.0, 0.0, -1.0], "m, world ENU, at each episode start"),
    Param("initial_euler", [0.0, 0.0, 0.0], "rad, (roll, pitch, yaw) at each episode start"),
    Param("wind_force", [0.0, 0.0, 0.0], "N, world, constant wind load"),
    Param("gust_std", 0.0, "N, std-dev of the Gauss-Markov gust force per axis", 0.0, 100.0),
    Param("gust_time_constant", 2.0, "s, gust correlation time", 0.01, 1000.0),
    Param("position_noise", 0.0, "m, std-dev of measured position", 0.0, 10.0),
    Param("velocity_noise", 0.0, "m/s, std-dev of measured velocity", 0.0, 10.0),
    Param("attitude_noise", 0.0, "rad, std-dev of measured Euler angles", 0.0, 1.0),
    Param("rate_noise", 0.0, "rad/s, std-dev of measured body rates", 0.0, 10.0),
    Param("seed", 0, "seed of every random disturbance and of the sensors", 0, 2**31 - 1),
    Param("sensors", False, "publish the IMU (imu) and the motion-capture pose (pose) and "
          "the truth on ground_truth instead of state: the estimator publishes state "
          "(./quad fly --estimator ekf; docs/estimator.md)", read_only=True),
    Param("pose_period", sensors.PRIMEX13.period, "s between motion-capture frames (a whole "
          "number of control periods)", 1e-4, 10.0),
    Param("pose_latency", sensors.PRIMEX13.latency, "s from a frame's acquisition to its "
          "delivery (a whole number of control periods)", 0.0, 10.0),
    Param("imu_turn_on_bias", True, "draw the IMU's turn-on biases (ICM-42688-P offsets)"),
    Param("viz_period", 0.1, "s of simulated time between path/markers updates for RViz and "
          "Foxglove; 0 = off, else at least control_period", 0.0, 3600.0),
    Param("path_length", 200, "poses kept in the flown path (the last ones; 200 at 0.1 s: "
          "one lap of the paper helix)", 1, 100000),
]


def _vec3(values, name):
    v = list(values)
    if len(v) != 3 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
        raise ValueError(f"{name} needs 3 finite numbers, got {list(values)}")
    return tuple(float(x) for x in v)


def build_plant(v: dict) -> Plant:
    """Plant from parameter values; ValueError with the reason if they do not fit."""
    if v["mode"] not in ("lockstep", "realtime"):
        raise ValueError(f"mode must be 'lockstep' or 'realtime', got {v['mode']!r}")
    if v["vehicle"] not in PRESETS:
        raise ValueError(f"vehicle must be one of {sorted(PRESETS)}, got {v['vehicle']!r}")
    base = PRESETS[v["vehicle"]]
    params = base.with_(
        mass=base.mass * v["mass_scale"], ixx=base.ixx * v["inertia_scale"],
        iyy=base.iyy * v["inertia_scale"], izz=base.izz * v["inertia_scale"],
        omega_max=v["omega_max"], frame=v["frame"],
        motor_time_constant=v["motor_time_constant"], linear_drag=v["linear_drag"])
    dist = Disturbances(
        wind_force=_vec3(v["wind_force"], "wind_force"), gust_std=v["gust_std"],
        gust_time_constant=v["gust_time_constant"], position_noise=v["position_noise"],
        velocity_noise=v["velocity_noise"], attitude_noise=v["attitude_noise"],
        rate_noise=v["rate_noise"], seed=int(v["seed"]))
    _vec3(v["initial_position"], "initial_position")
    _vec3(v["initial_euler"], "initial_euler")
    if 0.0 < v["viz_period"] < v["control_period"]:
        raise ValueError(f"viz_period must be 0 (off) or at least control_period "
                         f"({v['control_period']} s), got {v['viz_period']}")
    if v["sensors"]:
        sensor_suite(v)                 # the pose schedule must fit the control period
    return Plant(params, dist, max_substep=v["max_substep"])


def sensor_suite(v: dict) -> sensors.SensorSuite:
    """The IMU and the pose source of the parameters (quad_sim.sensors' datasheet noise)."""
    from dataclasses import replace
    period, seed = v["control_period"], int(v["seed"])
    mocap = replace(sensors.PRIMEX13, period=v["pose_period"], latency=v["pose_latency"])
    return sensors.SensorSuite(
        sensors.Imu(sensors.ICM42688P, period, seed, v["imu_turn_on_bias"]),
        sensors.Mocap(mocap, period, seed))


WATCH_PERIOD = 0.02    # s (wall), the lockstep watchdog
FOREIGN_CHECK_PERIOD = 0.1   # s (wall), graph queries for foreign publishers
# The lockstep topics the plant watches for publishers other than the graph's own
# (quad_core.contract.Topic.watched: the stepped topics and any participant's).
WATCHED = C.WATCHED


class PlantViz:
    """The flown path and the vehicle's markers, every ``viz_period`` s of simulated time.

    The latest reference, for its marker: a callback per step would cost the plant ~0.1 ms
    of Python in the lockstep loop, so the subscription belongs to a helper node that no
    executor spins: DDS keeps the latest message (depth 1), and drawing takes it, raw
    (decoded only if drawn). The markers go out as CDR bytes (quad_core.messages.MarkerWriter)."""

    def __init__(self, node: Node, path_length: int):
        self.node = node
        self.pub_path = node.create_publisher(Path, "path", QOS_PUB)
        self.pub_markers = node.create_publisher(MarkerArray, "markers", QOS_PUB)
        self.next_ns = 0
        self.path = M.PathBuffer(path_length)
        self.helper = None
        self._ref_sub = None
        self._ref_raw = None
        self.markers = M.MarkerWriter()

    def restart(self, path_length: int, t_ns: int) -> None:
        self.path = M.PathBuffer(path_length)
        self.next_ns = t_ns

    def due(self, t_ns: int, viz_period: float) -> bool:
        return t_ns >= self.next_ns and viz_period > 0.0

    def draw(self, t_ns: int, state, params, viz_period: float, path_length: int) -> None:
        """The flown path and the vehicle's markers at the current step (true state)."""
        viz_ns = round(viz_period * 1e9)
        self.next_ns += viz_ns          # on the grid of the episode start...
        if self.next_ns <= t_ns:        # ...unless it fell behind (period changed)
            self.next_ns = t_ns + viz_ns
        self._take_reference()
        if not viz.finite(state.position, state.quat):
            return
        stamp = M.ns_to_stamp(t_ns)
        self.path.resize(path_length)
        self.path.append(state.position, state.quat, stamp)
        self.pub_path.publish(self.path.serialized(stamp))
        ref = None
        if self._ref_raw is not None:
            _, r, _ = W.decode_reference(self._ref_raw)
            ref = r.position if r is not None else None
        self.pub_markers.publish(self.markers.serialized(
            viz.vehicle_markers(state.position, state.quat, params.arm_length, params.frame,
                                ref), stamp))

    def _take_reference(self) -> None:
        if self.helper is None:
            ctx = self.node.context
            self.helper = Node("plant_viz", context=ctx, enable_rosout=False,
                               start_parameter_services=False,
                               **_helper_args(getattr(self.node, "node_kwargs", {})))
            self._ref_sub = self.helper.create_subscription(
                MultiDOFJointTrajectory, "reference", _never_called, QOS_VIZ_INPUT, raw=True)
        sub = self._ref_sub
        with sub.handle:
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
        if taken is not None:
            self._ref_raw = taken[0]


def _never_called(_raw) -> None:
    """The callback of a subscription no executor spins (its messages are taken)."""


def _helper_args(node_kwargs: dict) -> dict:
    """A helper node's arguments in a process shared with other nodes (a container): its
    node's own --ros-args (namespace, remappings), without a rename of the node."""
    if "cli_args" not in node_kwargs:
        return {}
    args, out = list(node_kwargs["cli_args"]), []
    while args:
        a = args.pop(0)
        if a in ("-r", "--remap") and args and args[0].startswith(("__node:=", "__name:=")):
            args.pop(0)
            continue
        out.append(a)
    return {"cli_args": out,
            "use_global_arguments": node_kwargs.get("use_global_arguments", True)}


class Outbox:
    """The plant's lockstep messages, each kept for a recorder's replay requests
    (quad_core.replay.ReplayCache): the tick (/clock, episode_time) and the state of a step.
    Lockstep traffic as serialized bytes (quad_core.wire): same messages on the wire, no
    message objects built per step."""

    def __init__(self, node: Node, sensors: bool = False):
        """``sensors``: the plant publishes imu and pose instead of state (the estimator's)."""
        self.replay = ReplayCache(node)
        pub = lambda t, n: self.replay.add(  # noqa: E731
            node.create_publisher(t, n, QOS_LOCKSTEP_PUB))
        self.clock = pub(Clock, "/clock")
        self.episode = pub(TimeReference, "episode_time")
        self.state = None if sensors else pub(Odometry, "state")
        self.truth = pub(Odometry, "ground_truth")
        self.rotors = pub(JointState, "rotor_speeds")
        self.announced_ns = -1          # latest episode_time stamp sent
        self._state_cache = None
        self.sensors = None             # a SensorSuite when the sensors are on
        self._node = node

    def sensor_publishers(self) -> None:
        """imu and pose, for a plant with its sensors on (made once, at start)."""
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from sensor_msgs.msg import Imu
        self.imu = self.replay.add(self._node.create_publisher(Imu, "imu", QOS_LOCKSTEP_PUB))
        self.pose = self.replay.add(self._node.create_publisher(
            PoseWithCovarianceStamped, "pose", QOS_LOCKSTEP_PUB))

    def sensors_on(self, suite, start_ns: int, plant: Plant) -> None:
        """The sensors for this episode, from the plant's initial state."""
        self.sensors = suite
        suite.reset(start_ns, plant)

    def tick(self, ep, episode_time: bool = True) -> None:
        """/clock for t_k, and episode_time for it unless it was announced with t_(k-1)."""
        if episode_time or self.announced_ns != ep.t_ns:
            self.announce(ep, ep.t_ns)
        self.replay.publish(self.clock, ep.t_ns, W.encode_clock(ep.t_ns))

    def announce(self, ep, t_ns: int) -> None:
        self.replay.publish(self.episode, t_ns, W.encode_time_reference(
            t_ns, ep.start_ns, f"episode {ep.number}"))
        self.announced_ns = max(self.announced_ns, t_ns)

    def new_episode(self) -> None:
        self._state_cache = None

    def send_state(self, t_ns: int, plant: Plant) -> None:
        # Encoded once per step: a re-sent tick sends the same bytes (a second measure()
        # would draw new sensor noise and make the flight depend on the re-sends).
        if self.sensors is not None:
            self._send_sensors(t_ns, plant)
            return
        if self._state_cache is None or self._state_cache[0] != t_ns:
            meas = plant.measure()
            truth = None if plant.noise_free else W.encode_state(t_ns, plant.state())
            omega = plant.omega
            b = plant.params.thrust_factor
            self._state_cache = (t_ns, W.encode_state(t_ns, meas), truth,
                                 W.encode_rotors(t_ns, omega, [b * w * w for w in omega]))
        _, state, truth, rotors = self._state_cache
        self.replay.publish(self.state, t_ns, state)
        if truth is not None:
            self.replay.publish(self.truth, t_ns, truth)
        self.replay.publish(self.rotors, t_ns, rotors)


    def _send_sensors(self, t_ns: int, plant: Plant) -> None:
        """The sensors' messages of the step, the truth on ground_truth, the rotors."""
        from rclpy.serialization import serialize_message
        if self._state_cache is None or self._state_cache[0] != t_ns:
            imu, pose = self.sensors.measure(t_ns, plant)
            spec, dt = self.sensors.imu.spec, self.sensors.imu.period
            out = [(self.imu, t_ns, serialize_message(M.imu_to_msg(
                t_ns, imu.gyro, imu.accel, spec.gyro_noise_density ** 2 / dt,
                spec.accel_noise_density ** 2 / dt)))]
            if pose is not None:
                ms = self.sensors.mocap.spec
                out.append((self.pose, pose.t_ns, serialize_message(M.pose_to_cov_msg(
                    pose.t_ns, pose.position, pose.quat, ms.position_noise ** 2,
                    ms.attitude_noise ** 2))))
            omega = plant.omega
            b = plant.params.thrust_factor
            out.append((self.truth, t_ns, W.encode_state(t_ns, plant.state())))
            out.append((self.rotors, t_ns,
                        W.encode_rotors(t_ns, omega, [b * w * w for w in omega])))
            self._state_cache = (t_ns, out)
        for pub, stamp, data in self._state_cache[1]:
            self.replay.publish(pub, stamp, data)


def status_message(name: str, message: str, lock: L.Lockstep, rt: RealtimeInputs,
                   refusals: Refusals, values: dict, realtime: bool) -> DiagnosticStatus:
    """The plant's ``status``: the episode's outcome and figures (latched)."""
    ep, hold = lock.ep, lock.foreign
    st = DiagnosticStatus()
    st.name = name
    st.hardware_id = "quad_sim"
    ok = ep.outcome in (Outcome.RUNNING, Outcome.FINISHED)
    st.level = DiagnosticStatus.OK if ok else DiagnosticStatus.ERROR
    st.message = message
    vals = {"outcome": ep.outcome, "episode": ep.number,
            "sim_time": f"{ep.t_ns * 1e-9:.6f}",
            "episode_start": f"{ep.start_ns * 1e-9:.6f}",
            "steps": ep.steps, "saturated_steps": ep.saturated_steps,
            "refused_inputs": refusals.total,
            "failsafe": int(rt.failsafe_since is not None),
            "failsafe_steps": rt.failsafe_steps, "resent_ticks": ep.resent_ticks,
            "mode": values["mode"], "control_period": f"{lock.cfg.period_ns * 1e-9:.9f}",
            "foreign_held_s": f"{ep.foreign_held_s:.3f}",
            "foreign_publishers": "; ".join(f"{t}: {', '.join(n)}"
                                            for t, n in hold.present.items()),
            "foreign_publishers_seen": "; ".join(
                f"{t}: {', '.join(sorted(n))}" for t, n in sorted(hold.seen.items())),
            "refused": "; ".join(f"{k}: {v}" for k, v in refusals.counts.items())}
    if realtime:
        vals["waiting_steps"] = rt.waiting_steps
        vals.update({k: (f"{v:.3f}" if isinstance(v, float) else v) for k, v in
                     rt.deadlines.figures(ep.steps + 1 if ep.number else 0).items()})
    st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
    return st


def command_of(cmds: dict, last_cmd, params) -> tuple:
    """(U1, U2, U3, U4) of a step's thrust and torque; when one was refused for its content
    (None, counted), the previous command is held (hover before any)."""
    u1, tau = cmds["thrust"], cmds["torque"]
    if u1 is not None and tau is not None:
        return (u1, *tau)
    return last_cmd if last_cmd is not None else (params.mass * params.gravity, 0.0, 0.0, 0.0)


def foreign_publishers(node: Node, topics) -> dict:
    """The topics with more than one publisher: resolved name -> every publisher's node."""
    found = {}
    for t in topics:
        if node.count_publishers(t) > 1:
            name = node.resolve_topic_name(t)
            found[name] = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                                 for i in node.get_publishers_info_by_topic(name))
    return found


class PlantGraph:
    """What the plant asks of the ROS graph: whether the controllers (and the recorder)
    are there, and which lockstep topics have publishers other than the graph's own."""

    def __init__(self, node: Node, record_ack: bool):
        self.node = node
        # quad_core.contract.Topic.watched, and the recorder's acknowledgements if taken.
        self.watched = WATCHED + (("record_ack",) if record_ack else ())
        self._foreign_checked = -math.inf

    def controllers_there(self, min_subscribers: int) -> bool:
        n = self.node
        return bool(n.count_publishers("thrust") and n.count_publishers("torque")
                    and n.count_subscribers("episode_time")
                    and n.count_subscribers("state") >= min_subscribers)

    def check_foreign(self, now: float, lock: L.Lockstep) -> str | None:
        """Which lockstep topics have more than one publisher (every 0.1 s), into the
        protocol's hold (``lock.foreign``); the status to publish when that changed."""
        if now - self._foreign_checked < FOREIGN_CHECK_PERIOD:
            return None
        self._foreign_checked = now
        found = foreign_publishers(self.node, self.watched)
        hold = lock.foreign
        if not hold.update(found, now):
            return None
        if found:
            msg = f"held: foreign publishers on {hold.describe()}"
            self.node.get_logger().warning(msg + " (their messages are refused)")
        else:
            ep = lock.ep
            msg = "running" if ep.running else (ep.outcome or "waiting")
            self.node.get_logger().info("no foreign publishers left")
        return msg


class CommandInputs:
    """The plant's inputs: thrust and torque as serialized bytes (quad_core.wire), decoded
    (a bad one is refused, counted, and handed on as None) and handed to ``on_command(key,
    stamp, value)``; with ``record_ack`` the recorder's acknowledgements, handed to
    ``on_ack(ns)``: the stamp up to which it holds every lockstep message of the episode.
    Only the graph's own publishers are taken (quad_core.source_guard.SourceGuard).
    ``max_thrust()``: N, the bound a thrust is checked against."""

    def __init__(self, node: Node, refusals: Refusals, max_thrust, on_command, on_ack,
                 record_ack: bool):
        self.refusals = refusals
        self.max_thrust = max_thrust
        self.on_command = on_command
        self.on_ack = on_ack
        guarded_subscription(node, WrenchStamped, "thrust", self._on_thrust, QOS_LOCKSTEP,
                             refusals, raw=True)
        guarded_subscription(node, WrenchStamped, "torque", self._on_torque, QOS_LOCKSTEP,
                             refusals, raw=True)
        if record_ack:
            guarded_subscription(node, Time, "record_ack", self._on_ack, QOS_LOCKSTEP,
                                 refusals)

    def _on_thrust(self, data: bytes) -> None:
        stamp, u1, why = W.decode_thrust(data, self.max_thrust())
        if why:
            self.refusals.refuse(why)
        self.on_command("thrust", stamp, u1)

    def _on_torque(self, data: bytes) -> None:
        stamp, tau, why = W.decode_torque(data)
        if why:
            self.refusals.refuse(why)
        self.on_command("torque", stamp, tau)

    def _on_ack(self, msg) -> None:
        self.on_ack(msg.sec * 1_000_000_000 + msg.nanosec)


class PlantNode(Node):
    """The ROS side of the plant: publishers, subscriptions, timers, graph queries. The
    lockstep protocol's decisions are quad_core.lockstep's; the vehicle is quad_sim.plant."""

    def __init__(self, **node_kwargs):
        """``node_kwargs``: rclpy Node's (context, cli_args, ...), e.g. a container's."""
        super().__init__("plant", **node_kwargs)
        self.node_kwargs = node_kwargs
        self.plant = None
        self.failsafe = None
        self.last_cmd = None
        self.exit_code = 0
        self.done = False
        self.lock = None
        self.values = declare(self, PARAMS, build_plant, self._on_params)
        self.period_ns = int(round(self.values["control_period"] * 1e9))
        self.lockstep = self.values["mode"] == "lockstep"
        self.lock = L.Lockstep(L.Settings.from_values(self.values, WATCH_PERIOD),
                               time.monotonic())
        self.rt = RealtimeInputs(time.monotonic())
        # The plant is the clock: its reports carry its own simulated time.
        self.refusals = Refusals(self, stamp=lambda: M.ns_to_stamp(self.lock.ep.t_ns))
        self._make_publishers()
        self.graph = PlantGraph(self, bool(self.values["record_window"]))
        self.inputs = CommandInputs(self, self.refusals, self._max_thrust, self._on_command,
                                    self._on_ack, bool(self.values["record_window"]))
        self.create_service(Trigger, "~/reset", self._on_reset)
        if self.lockstep:
            self.create_timer(WATCH_PERIOD, self._watchdog, clock=STEADY)
        else:
            if self.values["autostart"]:
                self._start_episode()
            self.create_timer(self.values["control_period"], self._realtime_step,
                              clock=STEADY)
        self._publish_status("waiting for controllers" if self.lockstep else "running")

    def _make_publishers(self) -> None:
        self.out = Outbox(self, self.values["sensors"])
        if self.values["sensors"]:
            self.out.sensor_publishers()
        self.pub_status = self.create_publisher(DiagnosticStatus, "status", QOS_LATCHED)
        self.viz = PlantViz(self, self.values["path_length"])

    def helper_nodes(self) -> list:
        return [self.viz.helper] if self.viz.helper is not None else []

    # -- parameters ----------------------------------------------------------------------
    def _on_params(self, values: dict) -> None:
        self.values = values   # vehicle and disturbances are rebuilt at the next episode
        if self.lock is not None:
            self.lock.cfg = L.Settings.from_values(values, WATCH_PERIOD)

    # -- episodes ------------------------------------------------------------------------
    def _start_episode(self) -> None:
        """A new episode from the parameters (ValueError with the reason if they do not fit):
        the vehicle's, the protocol's and the real-time inputs' state, all new."""
        v = self.values
        plant = build_plant(v)
        now = time.monotonic()
        t_ns = self.lock.next_start_ns(self.out.announced_ns)
        p = plant.params
        self.plant = plant
        self.failsafe = Failsafe(p.mass, p.gravity, (p.ixx, p.iyy, p.izz),
                                 0.9 * p.max_thrust())
        plant.reset(position=v["initial_position"], euler=v["initial_euler"], t=t_ns * 1e-9)
        self.lock.start(t_ns, now)
        self.last_cmd = None
        self.rt = RealtimeInputs(now)                # grace at the start
        self.out.new_episode()
        if v["sensors"]:
            self.out.sensors_on(sensor_suite(v), t_ns, plant)
        self.viz.restart(v["path_length"], t_ns)
        self._publish_status("running")
        self._send_tick()
        self._send_state()

    def _ended(self, end: L.End) -> None:
        ep = self.lock.ep
        if end.last_state:
            self._send_state()
        self._publish_status(end.message)
        if end.outcome != Outcome.FINISHED:
            self.get_logger().warning(f"episode {ep.number} ended: {end.message}")
        else:
            self.get_logger().info(f"episode {ep.number} finished at "
                                   f"t={ep.t_ns * 1e-9:.2f} s after {ep.steps} steps")
        if end.give_up:
            self.get_logger().error(f"{end.message} ({self.values['startup_timeout']} s); "
                                    f"exiting")
            self.exit_code = 3
            self.done = True

    def _on_reset(self, request, response):
        end = self.lock.abort()
        if end is not None:
            self._ended(end)
        try:
            self._start_episode()
        except ValueError as e:
            response.success = False
            response.message = f"cannot reset: {e}"
            return response
        ep = self.lock.ep
        response.success = True
        response.message = f"episode {ep.number} started at t={ep.t_ns * 1e-9:.3f} s"
        return response

    def _carry_out(self, actions: list) -> None:
        """What the protocol decided (quad_core.lockstep), in order."""
        for a in actions:
            if a is L.RESEND:
                # The current step again (same bytes): an answer, or a record, is missing.
                self._send_tick()
                self._send_state()
            elif a is L.START:
                self._start_episode()
            elif isinstance(a, L.Step):
                self._step(a.commands)
            elif isinstance(a, L.End):
                self._ended(a)
            elif isinstance(a, L.Refuse):
                self.refusals.refuse(a.reason)

    def _step(self, cmds: dict) -> None:
        if self._advance(command_of(cmds, self.last_cmd, self.plant.params)):
            self.lock.sent(time.monotonic())

    def _advance(self, cmd) -> bool:
        """One control period with ``cmd``; the next state goes out. False: the episode
        ended (its last state went out too, recorded like every other)."""
        self.last_cmd = cmd
        t_ns = self.lock.advance()
        # episode_time for this time went out with the last state: the trajectory has
        # computed its reference meanwhile (lockstep order is still exact: stamps match).
        self._send_tick(episode_time=False)
        # ns / 1e9 is the double nearest the period (10_000_000 * 1e-9 is 0.010000000000000002)
        out = self.plant.step(cmd, self.period_ns / 1e9)
        self.plant.t = t_ns * 1e-9    # integer-ns time, no float drift
        ep = self.lock.ep
        if self.plant.saturated:
            ep.saturated_steps += 1
        end = self.lock.judge(out)
        if end is not None:
            self._ended(end)
            return False
        if ep.steps % 100 == 0:
            self._publish_status("running")
        self._send_state()
        return True

    def _watchdog(self) -> None:
        now = time.monotonic()
        msg = self.graph.check_foreign(now, self.lock)
        if msg is not None:
            self._publish_status(msg)
        ep = self.lock.ep
        ready = ep.number == 0 and self.values["autostart"] and \
            self.graph.controllers_there(self.values["min_subscribers"])
        self._carry_out(self.lock.watch(now, ready))

    # -- publishing ----------------------------------------------------------------------
    def _send_tick(self, episode_time: bool = True) -> None:
        self.out.tick(self.lock.ep, episode_time)

    def _send_state(self) -> None:
        ep = self.lock.ep
        self.out.send_state(ep.t_ns, self.plant)
        if not self.lockstep:
            self.rt.deadlines.sent(ep.t_ns, time.monotonic())
        nxt = ep.t_ns + self.period_ns
        if self.lock.announces(nxt):
            self.out.announce(ep, nxt)     # the trajectory's next tick, ahead of the step
        v = self.values
        if self.viz.due(ep.t_ns, v["viz_period"]):
            self.viz.draw(ep.t_ns, self.plant.state(), self.plant.params, v["viz_period"],
                          v["path_length"])

    def _publish_status(self, message: str) -> None:
        self.pub_status.publish(status_message(
            self.get_fully_qualified_name(), message, self.lock, self.rt, self.refusals,
            self.values, not self.lockstep))

    # -- commands ------------------------------------------------------------------------
    def _max_thrust(self) -> float:
        return self.plant.params.max_thrust() if self.plant else 1e3

    def _on_command(self, key: str, stamp, value) -> None:
        now = time.monotonic()
        if self.lockstep:
            self._carry_out(self.lock.offer(key, stamp, value, now))
        elif value is not None and self.lock.ep.running:
            why = self.rt.take(key, stamp, value, now, self.lock.ep, self.period_ns,
                               self.values["command_window"])
            if why:
                self.refusals.refuse(why)

    def _on_ack(self, ns: int) -> None:
        self._carry_out(self.lock.ack(ns, time.monotonic()))

    # -- real-time mode ------------------------------------------------------------------
    def _realtime_step(self) -> None:
        ep = self.lock.ep
        if not ep.running:
            return
        cmd, note = self.rt.command(time.monotonic(), self.period_ns * 1e-9,
                                    self.values["failsafe_timeout"], self.failsafe,
                                    self.plant.state(), ep.t_ns)
        if note is not None:
            level, text = note
            if level == "warning":
                self.get_logger().warning(text)
                self._publish_status(text)
            else:
                self.get_logger().info(text)
                self._publish_status("resumed after failsafe")
        self._advance(cmd)


make_node = PlantNode      # what a container builds (quad_bringup.container)


def main(args=None):
    from quad_core.node_tools import run
    raise SystemExit(run(PlantNode, args))


if __name__ == "__main__":
    main()

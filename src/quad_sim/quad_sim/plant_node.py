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
lockstep message it publishes is kept (node_tools.ReplayCache) so that a recorder can ask
for a step it missed. Only the graph's own publishers drive a flight: a topic with a second
publisher is refused by every node (node_tools.SourceGuard); while the plant sees one on any
lockstep topic, and ``foreign_grace`` s after, it does not step (and does not time out),
then sends the step again so that every node gets it from the graph's own publishers.

Real-time mode: a wall-clock timer steps the plant with the latest commands, each a step
of the episode at most ``command_window`` s old (deadline figures in ``status``). When thrust
or torque has not come for ``failsafe_timeout`` s (a controller died or hangs), the onboard
failsafe (quad_sim.failsafe) levels the vehicle, holds altitude 1 s, then descends at
0.5 m/s; normal control resumes as soon as both commands flow again. The status says so.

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
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, TimeReference
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from quad_core import messages as M
from quad_sim import viz
from quad_core import wire as W
from quad_sim.deadlines import Deadlines
from quad_sim.failsafe import Failsafe
from quad_core.node_tools import (QOS_LATCHED, QOS_LOCKSTEP, QOS_LOCKSTEP_PUB, QOS_PUB, STEADY,
                                 Param, Refusals, ReplayCache, StampSync, declare,
                                 guarded_subscription)
from quad_sim.plant import Disturbances, Outcome, Plant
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
    Param("seed", 0, "seed of every random disturbance", 0, 2**31 - 1),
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
    return Plant(params, dist, max_substep=v["max_substep"])


class PlantNode(Node):
    def __init__(self):
        super().__init__("plant")
        self.plant = None
        self.values = declare(self, PARAMS, build_plant, self._on_params)
        self.period_ns = int(round(self.values["control_period"] * 1e9))
        self.lockstep = self.values["mode"] == "lockstep"
        # The plant is the clock: its reports carry its own simulated time.
        self.refusals = Refusals(self, stamp=lambda: M.ns_to_stamp(getattr(self, "t_ns", 0)))
        self.exit_code = 0

        # Every lockstep message is kept for a recorder's replay requests (ReplayCache).
        self.replay = ReplayCache(self)
        lockstep_pub = lambda t, n: self.replay.add(  # noqa: E731
            self.create_publisher(t, n, QOS_LOCKSTEP_PUB))
        self.pub_clock = lockstep_pub(Clock, "/clock")
        self.pub_episode = lockstep_pub(TimeReference, "episode_time")
        self.pub_state = lockstep_pub(Odometry, "state")
        self.pub_truth = lockstep_pub(Odometry, "ground_truth")
        self.pub_rotors = lockstep_pub(JointState, "rotor_speeds")
        self.pub_status = self.create_publisher(DiagnosticStatus, "status", QOS_LATCHED)
        self.pub_path = self.create_publisher(Path, "path", QOS_PUB)
        self.pub_markers = self.create_publisher(MarkerArray, "markers", QOS_PUB)
        self._viz_next_ns = 0
        self._path = M.PathBuffer(self.values["path_length"])
        self._ref_sub = None
        self._viz_node = None
        self._ref_raw = None
        self._markers = None
        # Lockstep traffic as serialized bytes both ways (quad_core.wire): same messages on
        # the wire, no message objects built per step.
        # Only the controllers' own publishers are taken (node_tools.SourceGuard).
        self.input_guards = {}
        _, self.input_guards["thrust"] = guarded_subscription(
            self, WrenchStamped, "thrust", self._on_thrust, QOS_LOCKSTEP, self.refusals, raw=True)
        _, self.input_guards["torque"] = guarded_subscription(
            self, WrenchStamped, "torque", self._on_torque, QOS_LOCKSTEP, self.refusals, raw=True)
        # The recorder's acknowledgements (record_window > 0): the stamp up to which it
        # holds every lockstep message of the episode.
        self.record_window_ns = self.values["record_window"] * self.period_ns
        self.acked_ns = -1
        self._held = None              # (stamp, commands) waiting for the recorder
        self._held_since = None
        if self.record_window_ns:
            self.ack_sub, self.input_guards["record_ack"] = guarded_subscription(
                self, Time, "record_ack", self._on_ack, QOS_LOCKSTEP, self.refusals)
        self.create_service(Trigger, "~/reset", self._on_reset)
        # Publishers of the graph's lockstep topics other than the graph's own (checked by
        # the watchdog): while there are any, the flight is held, not timed out.
        self.foreign = {}
        self.foreign_seen = {}         # every foreign publisher seen: topic -> node names
        self.foreign_held_s = 0.0
        self.deadlines = Deadlines()
        self.sync = StampSync(("thrust", "torque"), self._on_commands)

        self.t_ns = 0                  # current simulated time
        self._announced_ns = -1        # latest episode_time stamp sent
        self.episode = 0
        self.episode_start_ns = 0
        self.steps = 0
        self.saturated_steps = 0
        self.resent_ticks = 0
        self.outcome = Outcome.RUNNING
        self.running = False
        self.last_cmd = None
        self.latest = {"thrust": None, "torque": None}
        self.fresh = {"thrust": -math.inf, "torque": -math.inf}   # wall time of receipt
        self.failsafe = None
        self.failsafe_since = None
        self.failsafe_steps = 0
        self.waiting_steps = 0
        self.wall_started = time.monotonic()
        if self.lockstep:
            self._wait_since = time.monotonic()
            self._last_send = time.monotonic()
            self.create_timer(0.02, self._watchdog, clock=STEADY)
        else:
            if self.values["autostart"]:
                self._start_episode()
            self.create_timer(self.values["control_period"], self._realtime_step,
                              clock=STEADY)
        self._publish_status("waiting for controllers" if self.lockstep else "running")

    # -- parameters ----------------------------------------------------------------------
    def _on_params(self, values: dict) -> None:
        self.values = values   # vehicle and disturbances are rebuilt at the next episode

    # -- episodes ------------------------------------------------------------------------
    def _start_episode(self) -> None:
        v = self.values
        self.plant = build_plant(v)
        p = self.plant.params
        self.failsafe = Failsafe(p.mass, p.gravity, (p.ixx, p.iyy, p.izz),
                                 0.9 * p.max_thrust())
        self.plant.reset(position=v["initial_position"], euler=v["initial_euler"],
                         t=self.t_ns * 1e-9)
        self.episode += 1
        self.episode_start_ns = self.t_ns
        self.steps = 0
        self.saturated_steps = 0
        self.resent_ticks = 0
        self.outcome = Outcome.RUNNING
        self.running = True
        self.sync.reset()
        self.sync.last_fired = self.t_ns - 1
        self.last_cmd = None
        self.latest = {"thrust": None, "torque": None}
        self.fresh = dict.fromkeys(self.latest, time.monotonic())   # grace at the start
        self.failsafe_since = None
        self.failsafe_steps = 0
        self.waiting_steps = 0
        self.deadlines = Deadlines()
        self._held = None
        self._held_since = None
        self.foreign_held_s = 0.0
        self._last_watchdog = time.monotonic()
        self._state_cache = None
        self._path = M.PathBuffer(v["path_length"])
        self._viz_next_ns = self.t_ns
        self._publish_status("running")
        self._send_tick()
        self._send_state()

    def _end_episode(self, outcome: str, message: str = "") -> None:
        self.running = False
        self.outcome = outcome
        self._publish_status(message or outcome)
        if outcome != Outcome.FINISHED:
            self.get_logger().warning(f"episode {self.episode} ended: {message or outcome}")
        else:
            self.get_logger().info(f"episode {self.episode} finished at "
                                   f"t={self.t_ns * 1e-9:.2f} s after {self.steps} steps")

    def _on_reset(self, request, response):
        if self.running:
            self._end_episode(Outcome.ABORTED, "reset")
        if self.episode > 0:
            # /clock stays monotonic across episodes, and the new episode's stamps start
            # after any tick announced in the old one (an aborted flight announced t_(k+1)).
            self.t_ns = max(self.t_ns, self._announced_ns) + self.period_ns
        try:
            self._start_episode()
        except ValueError as e:
            response.success = False
            response.message = f"cannot reset: {e}"
            return response
        response.success = True
        response.message = (f"episode {self.episode} started at t={self.t_ns * 1e-9:.3f} s")
        return response

    # -- publishing ----------------------------------------------------------------------
    def _send_tick(self, episode_time: bool = True) -> None:
        """/clock for t_k, and episode_time for it unless it was announced with t_(k-1)."""
        if episode_time or self._announced_ns != self.t_ns:
            self._announce(self.t_ns)
        self.replay.publish(self.pub_clock, self.t_ns, W.encode_clock(self.t_ns))

    def _announce(self, t_ns: int) -> None:
        self.replay.publish(self.pub_episode, t_ns, W.encode_time_reference(
            t_ns, self.episode_start_ns, f"episode {self.episode}"))
        self._announced_ns = max(self._announced_ns, t_ns)

    def _send_state(self) -> None:
        # Encoded once per step: a re-sent tick sends the same bytes (a second measure()
        # would draw new sensor noise and make the flight depend on the re-sends).
        if self._state_cache is None or self._state_cache[0] != self.t_ns:
            meas = self.plant.measure()
            truth = None
            if self.plant.dist.position_noise or self.plant.dist.velocity_noise \
                    or self.plant.dist.attitude_noise or self.plant.dist.rate_noise:
                truth = W.encode_state(self.t_ns, self.plant.state())
            omega = self.plant.omega
            b = self.plant.params.thrust_factor
            self._state_cache = (self.t_ns, W.encode_state(self.t_ns, meas), truth,
                                 W.encode_rotors(self.t_ns, omega, [b * w * w for w in omega]))
        _, state, truth, rotors = self._state_cache
        self.replay.publish(self.pub_state, self.t_ns, state)
        if truth is not None:
            self.replay.publish(self.pub_truth, self.t_ns, truth)
        self.replay.publish(self.pub_rotors, self.t_ns, rotors)
        if not self.lockstep:
            self.deadlines.sent(self.t_ns, time.monotonic())
        nxt = self.t_ns + self.period_ns
        dur = self.values["duration"]
        if self.running and not (dur > 0.0 and nxt - self.episode_start_ns > round(dur * 1e9)):
            self._announce(nxt)            # the trajectory's next tick, ahead of the step
        self._last_send = time.monotonic()
        if self.t_ns >= self._viz_next_ns and self.values["viz_period"] > 0.0:
            self._publish_viz(M.ns_to_stamp(self.t_ns))

    def _publish_viz(self, stamp) -> None:
        """The flown path and the vehicle's markers at the current step (true state)."""
        viz_ns = round(self.values["viz_period"] * 1e9)
        self._viz_next_ns += viz_ns          # on the grid of the episode start...
        if self._viz_next_ns <= self.t_ns:   # ...unless it fell behind (period changed)
            self._viz_next_ns = self.t_ns + viz_ns
        self._take_reference()
        s = self.plant.state()
        if not viz.finite(s.position, s.quat):
            return
        self._path.resize(self.values["path_length"])
        self._path.append(s.position, s.quat, stamp)
        self.pub_path.publish(self._path.serialized(stamp))
        ref = None
        if self._ref_raw is not None:
            _, r, _ = W.decode_reference(self._ref_raw)
            ref = r.position if r is not None else None
        p = self.plant.params
        self._markers = M.markers_to_msg(
            viz.vehicle_markers(s.position, s.quat, p.arm_length, p.frame, ref), stamp,
            self._markers)
        self.pub_markers.publish(self._markers)

    def _take_reference(self) -> None:
        """The latest reference, for its marker. A callback per step would cost the plant
        ~0.1 ms of Python in the lockstep loop, so the subscription belongs to a helper
        node with an executor of its own that only runs here, when drawing: DDS keeps the
        latest message (depth 1), taken raw (decoded only if drawn)."""
        if self._ref_sub is None:
            self._viz_node = Node("plant_viz", context=self.context, enable_rosout=False,
                                  start_parameter_services=False)
            self._ref_sub = self._viz_node.create_subscription(
                MultiDOFJointTrajectory, "reference", self._on_viz_reference, QOS_VIZ_INPUT,
                raw=True)
            self._viz_executor = SingleThreadedExecutor(context=self.context)
            self._viz_executor.add_node(self._viz_node)
        self._viz_executor.spin_once(timeout_sec=0.0)

    def _on_viz_reference(self, raw: bytes) -> None:
        self._ref_raw = raw

    def helper_nodes(self) -> list:
        return [self._viz_node] if self._viz_node is not None else []

    def _publish_status(self, message: str) -> None:
        st = DiagnosticStatus()
        st.name = self.get_fully_qualified_name()
        st.hardware_id = "quad_sim"
        ok = self.outcome in (Outcome.RUNNING, Outcome.FINISHED)
        st.level = DiagnosticStatus.OK if ok else DiagnosticStatus.ERROR
        st.message = message
        vals = {"outcome": self.outcome, "episode": self.episode,
                "sim_time": f"{self.t_ns * 1e-9:.6f}",
                "episode_start": f"{self.episode_start_ns * 1e-9:.6f}",
                "steps": self.steps, "saturated_steps": self.saturated_steps,
                "refused_inputs": self.refusals.total,
                "failsafe": int(self.failsafe_since is not None),
                "failsafe_steps": self.failsafe_steps, "resent_ticks": self.resent_ticks,
                "mode": self.values["mode"], "control_period": f"{self.period_ns * 1e-9:.9f}",
                "foreign_held_s": f"{self.foreign_held_s:.3f}",
                "foreign_publishers": "; ".join(f"{t}: {', '.join(n)}"
                                                for t, n in self.foreign.items()),
                "foreign_publishers_seen": "; ".join(
                    f"{self.resolve_topic_name(t)}: {', '.join(sorted(n))}"
                    for t, n in sorted(self.foreign_seen.items())),
                "refused": "; ".join(f"{k}: {v}" for k, v in self.refusals.counts.items())}
        if not self.lockstep:
            vals["waiting_steps"] = self.waiting_steps
            vals.update({k: (f"{v:.3f}" if isinstance(v, float) else v) for k, v in
                         self.deadlines.figures(self.steps + 1 if self.episode else 0).items()})
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        self.pub_status.publish(st)

    # -- commands ------------------------------------------------------------------------
    def _on_thrust(self, data: bytes) -> None:
        stamp, u1, why = W.decode_thrust(data, self.plant.params.max_thrust() if self.plant
                                         else 1e3)
        if why:
            self.refusals.refuse(why)
        if self.lockstep:
            self._offer("thrust", stamp, u1)
        elif u1 is not None:
            self._take_realtime("thrust", stamp, u1)

    def _on_torque(self, data: bytes) -> None:
        stamp, tau, why = W.decode_torque(data)
        if why:
            self.refusals.refuse(why)
        if self.lockstep:
            self._offer("torque", stamp, tau)
        elif tau is not None:
            self._take_realtime("torque", stamp, tau)

    def _take_realtime(self, key, stamp, value) -> None:
        """Real time: a command answers a state the plant sent in this episode, at most
        ``command_window`` s ago; it must not be older than the one already held."""
        if not self.running:
            return
        if stamp > self.t_ns:
            self.refusals.refuse(f"{key}: stamp from the future")
            return
        if (stamp < self.episode_start_ns or (stamp - self.episode_start_ns) % self.period_ns
                or self.t_ns - stamp > self.values["command_window"] * 1e9):
            self.refusals.refuse(f"{key}: stamp outside the command window")
            return
        held = self.latest[key]
        if held is not None and stamp < held[0]:
            self.refusals.refuse(f"{key}: out-of-order stamp")
            return
        self.latest[key] = (stamp, value)
        self.fresh[key] = time.monotonic()
        other = self.latest["torque" if key == "thrust" else "thrust"]
        if other is not None and other[0] == stamp:
            self.deadlines.answered(stamp, time.monotonic())

    def _on_ack(self, msg) -> None:
        ns = msg.sec * 1_000_000_000 + msg.nanosec
        if ns > self.acked_ns:
            self.acked_ns = ns
        if self._held is not None and self._record_allows():
            stamp, cmds = self._held
            self._held = None
            self._held_since = None
            self._on_commands(stamp, cmds)

    def _record_allows(self) -> bool:
        """May the plant step from t_k to t_(k+1)? Only while the recorder holds every step
        up to t_(k+1) - record_window: the publishers' replay caches keep 1000 steps, more
        than the window, so whatever the recorder still misses can be sent again from them."""
        if not self.record_window_ns:
            return True
        acked = max(self.acked_ns, self.episode_start_ns - self.period_ns)
        return self.t_ns + self.period_ns - acked <= self.record_window_ns

    def _offer(self, key, stamp, value) -> None:
        if not self.running or stamp is None:     # None: not even a message (refused)
            return
        if stamp != self.t_ns:
            if stamp > self.t_ns:
                self.refusals.refuse(f"{key}: stamp from the future")
            elif (stamp < self.episode_start_ns
                  or (stamp - self.episode_start_ns) % self.period_ns):
                self.refusals.refuse(f"{key}: stale stamp (not a step of this episode)")
            return   # else a late duplicate of an answered step: dropped, not an error
        self.sync.add(key, stamp, value)

    def _on_commands(self, stamp: int, cmds: dict) -> None:
        if self._holding(time.monotonic()):
            # Someone else publishes on a lockstep topic (or did a moment ago): another
            # node may have refused this step's messages. Do not step; the step is sent
            # again once the graph is clean, and answered again (same bytes) for everyone.
            self.sync.last_fired = stamp - 1
            self._resend_after_hold = True
            return
        if not self._record_allows():
            self._held = (stamp, cmds)           # stepped when the recorder catches up
            self._held_since = time.monotonic()
            return
        u1, tau = cmds["thrust"], cmds["torque"]
        if u1 is None or tau is None:
            # Refused (counted above): hold the previous command for this step.
            if self.last_cmd is None:
                p = self.plant.params
                self.last_cmd = (p.mass * p.gravity, 0.0, 0.0, 0.0)
            cmd = self.last_cmd
        else:
            cmd = (u1, *tau)
        self._advance(cmd)
        if self.running:
            self._send_state()
            self._wait_since = time.monotonic()

    def _advance(self, cmd) -> None:
        self.last_cmd = cmd
        self.t_ns += self.period_ns
        self.steps += 1
        # episode_time for this time went out with the last state: the trajectory has
        # computed its reference meanwhile (lockstep order is still exact: stamps match).
        self._send_tick(episode_time=False)
        # ns / 1e9 is the double nearest the period (10_000_000 * 1e-9 is 0.010000000000000002)
        out = self.plant.step(cmd, self.period_ns / 1e9)
        self.plant.t = self.t_ns * 1e-9    # integer-ns time, no float drift
        if self.plant.saturated:
            self.saturated_steps += 1
        if out != Outcome.RUNNING:
            self._end_episode(out)
            return
        dur = self.values["duration"]
        if dur > 0.0 and self.t_ns - self.episode_start_ns >= int(round(dur * 1e9)):
            self._send_state()
            self._end_episode(Outcome.FINISHED)
        elif self.steps % 100 == 0:
            self._publish_status("running")

    def _watchdog(self) -> None:
        now = time.monotonic()
        self._check_foreign(now)
        if self.episode == 0:
            if not self.values["autostart"]:
                if now - self.wall_started > self.values["startup_timeout"]:
                    self._give_up("nobody started an episode (~/reset) within "
                                  "startup_timeout")
                return
            if self.count_publishers("thrust") and self.count_publishers("torque") \
                    and self.count_subscribers("episode_time") \
                    and self.count_subscribers("state") >= self.values["min_subscribers"] \
                    and not self.foreign:
                self._start_episode()
                self._wait_since = now
            elif now - self.wall_started > self.values["startup_timeout"]:
                self._give_up("controllers did not appear within startup_timeout")
            return
        if not self.running:
            return
        if self._holding(now):
            # Someone else publishes on a lockstep topic: the nodes refuse that topic's
            # messages. Hold (and keep re-sending) rather than time out; the flight goes on
            # unchanged once only the graph is left.
            self.foreign_held_s += now - self._last_watchdog
            self._wait_since = now
            if self._held_since is not None:
                self._held_since = now
        elif self._resend_after_hold:
            self._resend_after_hold = False
            self._resend()
        self._last_watchdog = now
        if self._held is not None:
            if now - self._held_since > self.values["record_timeout"]:
                self._end_episode(Outcome.RECORD_TIMEOUT,
                                  f"the recorder acknowledged nothing after "
                                  f"t={self.acked_ns * 1e-9:.3f} s within "
                                  f"{self.values['record_timeout']} s")
            elif now - self._last_send > self.values["resend_period"]:
                # The recorder may have refused this step's messages (a foreign publisher
                # on its topics): send it again so it sees where the flight is and asks for
                # the steps it lacks.
                self._resend()
            return
        waited = now - self._wait_since
        # The first step of an episode may also wait for discovery to finish.
        limit = self.values["command_timeout"] if self.steps else max(
            self.values["command_timeout"], self.values["startup_timeout"])
        if waited > limit:
            missing = [k for k in self.sync.keys
                       if k not in self.sync.pending.get(self.t_ns, {})]
            self._end_episode(Outcome.COMMAND_TIMEOUT,
                              f"no {' and '.join(missing)} for t={self.t_ns * 1e-9:.3f} s "
                              f"within {limit} s")
        elif now - self._last_send > self.values["resend_period"]:
            self._resend()

    def _resend(self) -> None:
        """Send the current step again (same bytes): an answer, or a record, is missing."""
        self.resent_ticks += 1
        self._send_tick()
        self._send_state()

    _last_watchdog = 0.0
    _resend_after_hold = False
    _foreign_gone_at = -math.inf

    def _holding(self, now: float) -> bool:
        return bool(self.foreign) or now - self._foreign_gone_at < self.values["foreign_grace"]
    # The lockstep topics the plant watches for publishers other than the graph's own.
    WATCHED = ("thrust", "torque", "state", "reference", "attitude_setpoint",
               "rotor_speeds", "episode_time", "/clock")

    def _check_foreign(self, now: float) -> None:
        """Which lockstep topics have more than one publisher (every 0.1 s)."""
        if now - getattr(self, "_foreign_checked", 0.0) < 0.1:
            return
        self._foreign_checked = now
        found = {}
        for t in self.WATCHED + (("record_ack",) if self.record_window_ns else ()):
            if self.count_publishers(t) > 1:
                infos = self.get_publishers_info_by_topic(self.resolve_topic_name(t))
                found[t] = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                                  for i in infos)
        for t, n in found.items():
            self.foreign_seen.setdefault(t, set()).update(n)
        if found != self.foreign:
            self.foreign = found
            if found:
                what = "; ".join(f"{self.resolve_topic_name(t)} from {', '.join(n)}"
                                 for t, n in found.items())
                msg = f"held: foreign publishers on {what}"
                self.get_logger().warning(msg + " (their messages are refused)")
                self.foreign_events += 1
            else:
                self._foreign_gone_at = now
                msg = "running" if self.running else (self.outcome or "waiting")
                self.get_logger().info("no foreign publishers left")
            self._publish_status(msg)

    foreign_events = 0
    foreign_seen: dict = {}

    def _give_up(self, why: str) -> None:
        """No episode can start: say so and end the node (exit code 3)."""
        self.episode = 1
        self._end_episode(Outcome.COMMAND_TIMEOUT, why)
        self.get_logger().error(f"{why} ({self.values['startup_timeout']} s); exiting")
        self.exit_code = 3
        self.done = True

    done = False
    _last_rt_tick = None

    # -- real-time mode ------------------------------------------------------------------
    def _realtime_step(self) -> None:
        if not self.running:
            return
        now = time.monotonic()
        self.deadlines.tick(now)
        # A loop that was itself held up (descheduled on a loaded machine) has not yet
        # handled the commands that came meanwhile: its own stall is not the controllers'
        # silence.
        period = self.period_ns * 1e-9
        gap = now - self._last_rt_tick if self._last_rt_tick is not None else period
        self._last_rt_tick = now
        if gap > 2.0 * period:
            for k in self.fresh:
                self.fresh[k] += gap - period
        silent = [k for k, t in self.fresh.items()
                  if now - t > self.values["failsafe_timeout"]]
        if silent:
            if self.failsafe_since is None:
                self.failsafe_since = now
                msg = f"failsafe: no {' and '.join(silent)} for " \
                      f"{self.values['failsafe_timeout']} s; levelling, then descending"
                self.get_logger().warning(msg)
                self._publish_status(msg)
            cmd = self.failsafe.command(self.plant.state(), now - self.failsafe_since)
            self.failsafe_steps += 1
        elif self.latest["thrust"] is None or self.latest["torque"] is None:
            # A new episode before its first commands: hold level, like the failsafe's hold.
            cmd = self.failsafe.command(self.plant.state(), 0.0)
            self.waiting_steps += 1
        else:
            if self.failsafe_since is not None:
                self.failsafe_since = None
                self.get_logger().info("controllers are back: normal control resumed")
                self._publish_status("resumed after failsafe")
            thrust, torque = self.latest["thrust"], self.latest["torque"]
            self.deadlines.applied(min(thrust[0], torque[0]), self.t_ns)
            cmd = (thrust[1], *torque[1])
        self._advance(cmd)
        if self.running:
            self._send_state()


def main(args=None):
    from quad_core.node_tools import run
    raise SystemExit(run(PlantNode, args))


if __name__ == "__main__":
    main()

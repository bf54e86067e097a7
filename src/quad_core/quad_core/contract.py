"""The stack's message contract: every topic, its standard type, frame and publisher, the
sanity bounds and the checks a received message must pass.

Both encodings of the contract use these definitions: :mod:`quad_core.messages` (rclpy
message objects) and :mod:`quad_core.wire` (the same messages as serialized CDR, for the
lockstep path). Their agreement, message by message and byte by byte, is tested against
rclpy's own serialization (``src/quad_core/test/test_wire.py``, ``test_contract.py``).
ROS-free.

Topic names are relative, so a namespace such as /quad1 applies to all of them ("clock"
too: /clock without a namespace).
"""
from __future__ import annotations

from dataclasses import dataclass
import functools
import math
import sys
from typing import Callable

from quad_core.params import from_values
from quad_core.rotation import quat_to_euler, quat_to_matrix
from quad_core.types import Reference, VehicleState

WORLD_FRAME = "world"
BODY_FRAME = "base_link"
ROTOR_NAMES = ("m1", "m2", "m3", "m4")

# Sanity bounds: anything beyond is a broken message, not a state of this vehicle.
MAX_POSITION = 1.0e5    # m
MAX_SPEED = 1.0e3       # m/s
MAX_RATE = 1.0e3        # rad/s
MAX_ACCEL = 1.0e3       # m/s^2
MAX_ROTOR_SPEED = 1.0e5  # rad/s


@dataclass(frozen=True)
class Topic:
    """One topic of the graph. The lists the nodes work from (the plant's foreign-publisher
    watch, the recorder's lockstep set and subscriptions, the flight table's decoders, the
    MCAP's simulated-time topics) are derived from these fields; see the derivations below
    :data:`TOPICS`."""

    name: str            # relative name
    type: str            # ROS 2 interface, e.g. "nav_msgs/msg/Odometry"
    publisher: str       # the graph's node that publishes it (its only publisher)
    frame: str = ""      # header.frame_id ("" where the type has no header)
    stepped: bool = False   # one message per control step, stamped with the step
    sim_time: bool = True   # its header is stamped on the plant's clock
    sensors: bool = False   # published only with the sensors on (the estimator in the loop)
    doc: str = ""
    # The name its publisher creates it under when not ``name``: "/clock", ROS's clock
    # topic (remapped to <ns>/clock in a namespace, quad_bringup.graph.node_args).
    node_name: str = ""
    # In the record's lockstep set (quad_bringup.bag.LOCKSTEP_TOPICS): the launcher starts
    # the episode only once the recorder has it from the graph's own publisher alone, and
    # the recorder guards and validates it. None: as ``stepped``.
    lockstep: bool | None = None
    # Taken by the recorder only from the graph's own publisher and only when valid, with
    # its lost steps asked for again (record_replay). None: as ``lockstep``.
    guarded: bool | None = None
    # The plant's foreign-publisher watch holds the flight while it has a second
    # publisher. None: as ``stepped``.
    watched: bool | None = None
    # The flight table's name for its values (quad_bringup.flight_table decodes it);
    # "" if the table does not read it.
    table: str = ""
    # A lockstep topic published every few steps (a sensor's frames): the publisher's
    # parameters (period, latency), in s. Its message stamps lie on start - latency +
    # k * period, each delivered with the step at start + k * period (frame_grids); the
    # record keeps every frame as it keeps every step. (): one message per step.
    frames: tuple = ()

    def __post_init__(self):
        # Frozen: the defaults that follow other fields are filled in here.
        if self.lockstep is None:
            object.__setattr__(self, "lockstep", self.stepped)
        if self.guarded is None:
            object.__setattr__(self, "guarded", self.lockstep)
        if self.watched is None:
            object.__setattr__(self, "watched", self.stepped)

    @property
    def published_as(self) -> str:
        """The name the publishing node uses (``/clock`` for the clock)."""
        return self.node_name or self.name


# Node names of the graph (Figure 2 of the study). The two loops are roles: any registered
# position loop (LOOPS) publishes the position loop's topics, any attitude loop the
# attitude loop's.
PLANT, REFERENCE, POSITION_LOOP, ATTITUDE_LOOP = "plant", "reference", "position", "attitude"
# The state estimator (quad_estimator, ./quad fly --estimator ekf): with it, the plant
# publishes its sensors (imu, pose) and its truth (ground_truth), the estimator ``state``.
ESTIMATOR = "estimator"
ESTIMATORS = ("ekf",)
RECORDER = "flight_recorder"      # the launcher's node (./quad fly), or a tuner worker


@dataclass(frozen=True)
class Loop:
    """One control law that can fill a role of the graph, as its package registers it (an
    entry point of group LOOP_GROUP that names this object): its package, executable and
    node name, its parameters (``params``: a dataclass of quad_core.params fields), the law
    they make (``build(params) -> law``) and the gains the GA may tune (``tuning``)."""

    role: str          # POSITION_LOOP or ATTITUDE_LOOP
    name: str          # what ./quad fly --position / --attitude takes
    package: str
    executable: str
    node: str          # also the name of its entry point
    params: type
    build: Callable
    tuning: tuple = ()     # quad_core.params.Gain
    study: bool = False    # one of the study's two loops (it has a paper preset)
    baseline: str = ""     # the config whose gains the GA scores first ("": the graph's)
    advice: Callable | None = None   # params -> a warning to log on a change ("": none)

    def law(self, values):
        """The law of parameter values ``{name: value}`` (ValueError with the reason when
        the law refuses them)."""
        return self.build(from_values(self.params, values))


LOOP_GROUP = "quad_core.loops"   # setuptools entry points: <node> = <module>:<Loop object>


@functools.cache
def registered_loops() -> tuple:
    """Every Loop the installed packages register (entry points of LOOP_GROUP), by role,
    the study's first, then by name. RuntimeError naming every wrong registration."""
    from importlib.metadata import entry_points
    loops, problems = [], []
    for ep in entry_points(group=LOOP_GROUP):
        try:
            lp = ep.load()
        except Exception as e:   # noqa: BLE001 (a broken package: say which, and why)
            problems.append(f"{ep.name} = {ep.value} cannot be loaded: "
                            f"{type(e).__name__}: {e}")
            continue
        if not isinstance(lp, Loop) or lp.node != ep.name or \
                lp.role not in (POSITION_LOOP, ATTITUDE_LOOP):
            problems.append(f"{ep.name} = {ep.value} is not a Loop of node {ep.name!r} "
                            f"and role {POSITION_LOOP} or {ATTITUDE_LOOP}")
            continue
        loops.append(lp)
    for key, what in ((lambda lp: lp.node, "node"), (lambda lp: (lp.role, lp.name), "loop")):
        seen = [key(lp) for lp in loops]
        problems += [f"two loops register {what} {k}" for k in set(seen) if seen.count(k) > 1]
    if problems:
        raise RuntimeError(f"{LOOP_GROUP} entry points: " + "; ".join(sorted(problems)))
    return tuple(sorted(loops, key=lambda lp: (lp.role, not lp.study, lp.name)))


def _default_loops() -> dict:
    """role -> the name of the study's loop of that role (the one flown by default)."""
    out = {}
    for role in (POSITION_LOOP, ATTITUDE_LOOP):
        study = [lp.name for lp in registered_loops() if lp.role == role and lp.study]
        if len(study) != 1:
            raise RuntimeError(
                f"{len(study)} {role} loops of the study are registered ({LOOP_GROUP} entry "
                f"points), not one: is the workspace built and sourced (./quad setup)?")
        out[role] = study[0]
    return out


def __getattr__(name: str):
    """LOOPS (every registered Loop) and DEFAULT_LOOPS (role -> the study's loop), read from
    the entry points when first asked for."""
    if name == "LOOPS":
        return registered_loops()
    if name == "DEFAULT_LOOPS":
        return _default_loops()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def loop_names(role: str) -> list:
    """The names ``--position`` (role POSITION_LOOP) or ``--attitude`` takes."""
    return [lp.name for lp in registered_loops() if lp.role == role]


def loop_of_node(node: str) -> Loop | None:
    """The loop a node of the graph runs, or None (the plant, the reference)."""
    return next((lp for lp in registered_loops() if lp.node == node), None)


def loop(role: str, name: str) -> Loop:
    """The loop ``name`` of ``role``; ValueError naming the choices otherwise."""
    for lp in registered_loops():
        if lp.role == role and lp.name == name:
            return lp
    names = ", ".join(loop_names(role))
    raise ValueError(f"no {role} loop {name!r} (one of {names})")


def publishers(position: str | None = None, attitude: str | None = None,
               estimator: str = "") -> dict:
    """Topic name -> the node that publishes it in a graph flying this pair of loops (by
    default the study's), and the estimator when ``estimator`` names one of ESTIMATORS:
    then ``state`` is its."""
    position = position or _default_loops()[POSITION_LOOP]
    attitude = attitude or _default_loops()[ATTITUDE_LOOP]
    nodes = {PLANT: PLANT, REFERENCE: REFERENCE, RECORDER: RECORDER,
             POSITION_LOOP: loop(POSITION_LOOP, position).node,
             ATTITUDE_LOOP: loop(ATTITUDE_LOOP, attitude).node, ESTIMATOR: ESTIMATOR}
    # A participant's publisher is its own node's name. The sensors' topics are in a graph
    # with the estimator only.
    out = {t.name: nodes.get(t.publisher, t.publisher) for t in TOPICS
           if estimator or not t.sensors}
    if estimator:
        out["state"] = ESTIMATOR
    return out


# The graph's own topics.
GRAPH_TOPICS = (
    Topic("clock", "rosgraph_msgs/msg/Clock", PLANT, stepped=True, node_name="/clock",
          doc="simulated time; the plant owns it"),
    Topic("episode_time", "sensor_msgs/msg/TimeReference", PLANT, stepped=True, table="episode",
          doc="header.stamp = sim time t of the step; time_ref = the episode's start; the "
              "trajectory runs on t - time_ref"),
    Topic("state", "nav_msgs/msg/Odometry", PLANT, WORLD_FRAME, stepped=True, table="state",
          doc="pose in world (ENU), orientation quaternion (x, y, z, w); twist in "
              "child_frame_id base_link (FLU): linear = body-frame velocity, angular = "
              "(p, q, r)"),
    Topic("rotor_speeds", "sensor_msgs/msg/JointState", PLANT, BODY_FRAME, stepped=True,
          table="rotors",
          doc="name m1..m4, velocity[i] = Omega_i (rad/s), effort[i] = rotor thrust (N)"),
    Topic("reference", "trajectory_msgs/msg/MultiDOFJointTrajectory", REFERENCE, WORLD_FRAME,
          stepped=True, table="ref",
          doc="one point: transform translation = position (m), rotation = yaw; "
              "velocities[0] linear = velocity (m/s), angular.z = yaw rate; "
              "accelerations[0] linear = acceleration (m/s^2)"),
    Topic("attitude_setpoint", "geometry_msgs/msg/QuaternionStamped", POSITION_LOOP,
          WORLD_FRAME, stepped=True, table="sp", doc="desired attitude (phi_d, theta_d, psi_d)"),
    Topic("thrust", "geometry_msgs/msg/WrenchStamped", POSITION_LOOP, BODY_FRAME, stepped=True,
          table="thrust", doc="force.z = U1 (N)"),
    Topic("torque", "geometry_msgs/msg/WrenchStamped", ATTITUDE_LOOP, BODY_FRAME, stepped=True,
          table="torque", doc="torque = (U2, U3, U4) (N m)"),
    Topic("status", "diagnostic_msgs/msg/DiagnosticStatus", PLANT, sim_time=False, lockstep=True,
          doc="latched: the episode's outcome and the plant's figures"),
    Topic("ground_truth", "nav_msgs/msg/Odometry", PLANT, WORLD_FRAME, guarded=True, table="truth",
          doc="as state, without sensor noise (published only when noise or the sensors "
              "are on)"),
    Topic("imu", "sensor_msgs/msg/Imu", PLANT, BODY_FRAME, stepped=True, sensors=True,
          doc="with the sensors on (the estimator in the loop): angular_velocity = mean body "
              "rate, linear_acceleration = specific force of the period that ended at the "
              "stamp; no orientation (orientation_covariance[0] = -1)"),
    Topic("pose", "geometry_msgs/msg/PoseWithCovarianceStamped", PLANT, WORLD_FRAME,
          sensors=True, lockstep=True, watched=True, frames=("pose_period", "pose_latency"),
          doc="with the sensors on: the motion-capture pose, stamped with its acquisition "
              "time, delivered pose_latency s later, every pose_period s"),
    Topic("reference_path", "nav_msgs/msg/Path", REFERENCE, WORLD_FRAME,
          doc="latched: the whole reference trajectory, for viewers"),
    Topic("path", "nav_msgs/msg/Path", PLANT, WORLD_FRAME, doc="the flown path (last poses)"),
    Topic("markers", "visualization_msgs/msg/MarkerArray", PLANT, WORLD_FRAME,
          doc="the vehicle and its reference point (geometry in quad_sim.viz)"),
    Topic("record_ack", "builtin_interfaces/msg/Time", RECORDER, sim_time=False,
          doc="the stamp up to which the recorder holds every step (the plant's "
              "record_window waits for it)"),
    Topic("record_replay", "std_msgs/msg/String", RECORDER, sim_time=False,
          doc="'<topic> <first ns> <last ns>': the publisher of <topic> sends those steps "
              "again on replay/<topic>"),
)


# -- lockstep participants declared outside quad_core -----------------------------------
# A package adds a participant to the graph with an entry point of this group in its
# setup.py: entry_points={"quad_core.participants": ["<name> = <module>:<attribute>"]},
# the attribute a Topic or a sequence of Topics (docs/design.md, Adding a participant).
PARTICIPANTS_GROUP = "quad_core.participants"


class ParticipantError(ValueError):
    """A participant's declaration does not fit the contract (the message names it)."""


def participant_topics(entry_points, graph_topics=GRAPH_TOPICS) -> tuple:
    """The topics the ``entry_points`` (importlib.metadata.EntryPoint, or anything with
    ``name``, ``value`` and ``load()``) declare, in the order of their names;
    ParticipantError when one does not load or its topics clash with the graph's."""
    taken = {t.name: "the graph" for t in graph_topics}
    out = []
    for ep in sorted(entry_points, key=lambda e: e.name):
        where = f"participant {ep.name!r} ({PARTICIPANTS_GROUP}: {ep.value})"
        try:
            declared = ep.load()
        except Exception as e:       # noqa: BLE001 (whatever its import raises)
            raise ParticipantError(f"{where} does not load: {e!r}") from e
        topics = (declared,) if isinstance(declared, Topic) else tuple(declared)
        for t in topics:
            if not isinstance(t, Topic):
                raise ParticipantError(f"{where}: {t!r} is not a quad_core.contract.Topic")
            if not t.name or t.name.startswith("/") or not t.publisher:
                raise ParticipantError(f"{where}: topic {t.name!r} needs a relative name "
                                       f"and a publisher")
            if t.name in taken:
                raise ParticipantError(f"{where}: topic {t.name!r} is already declared by "
                                       f"{taken[t.name]}")
            if t.table:
                raise ParticipantError(f"{where}: topic {t.name!r}: the flight table's "
                                       f"columns are the graph's own (table must be \"\")")
            taken[t.name] = where
            out.append(t)
    return tuple(out)


def installed_participants() -> tuple:
    """The topics of every installed participant (entry points of PARTICIPANTS_GROUP)."""
    from importlib.metadata import entry_points
    return participant_topics(entry_points(group=PARTICIPANTS_GROUP))


def _participants_or_exit() -> tuple:
    """installed_participants(); a declaration that does not fit ends the process with its
    one-line reason (exit 2) instead of a traceback from whichever import came first."""
    try:
        return installed_participants()
    except ParticipantError as e:
        print(f"quad_core.contract: {e}", file=sys.stderr)
        raise SystemExit(2) from None


# Every topic: the graph's, then the installed participants'. The only list of topics;
# every other one is derived from it here or by the module that uses it.
TOPICS = GRAPH_TOPICS + _participants_or_exit()


def names(topics, field: str) -> tuple:
    """The names of the ``topics`` whose ``field`` is true, in their order."""
    return tuple(t.name for t in topics if getattr(t, field))


BY_NAME = {t.name: t for t in TOPICS}
# One message per control step, in the order the graph's cycle sends them (imu: in a graph
# with the estimator only, as publishers() says).
STEPPED = names(TOPICS, "stepped")
# The record's lockstep set, and every topic the recorder guards (Topic.lockstep, .guarded).
LOCKSTEP = names(TOPICS, "lockstep")
GUARDED = names(TOPICS, "guarded")
# The plant's foreign-publisher watch, under the names the publishers use (Topic.watched).
WATCHED = tuple(t.published_as for t in TOPICS if t.watched)
# Topic -> the flight table's name for it (Topic.table).
TABLE = {t.name: t.table for t in TOPICS if t.table}
# The lockstep topics published every few steps (Topic.frames).
FRAMED = {t.name: t.frames for t in TOPICS if t.frames}


def frame_grids(values: dict) -> dict:
    """Topic -> (period_ns, offset_ns) of the topics with frames (Topic.frames), from
    their publisher's parameter ``values``: the stamps of an episode from ``start`` are
    start + offset + k * period_ns (k = 0, 1, ...), the one of k delivered with the step
    at start + k * period_ns."""
    return {name: (round(values[period] * 1e9), -round(values[latency] * 1e9))
            for name, (period, latency) in FRAMED.items()}


def omega_d(omega) -> float:
    """Residual rotor speed Omega_d = Omega4 + Omega2 - Omega3 - Omega1 (rad/s), eq. (11),
    of the rotor speeds in the order of ``rotor_speeds`` (m1..m4)."""
    return omega[3] + omega[1] - omega[2] - omega[0]


# Spin sign sigma_i of rotors m1..m4: +1 when the rotor's reaction torque on the body is
# +z, i.e. the rotor turns clockwise seen from above (angular velocity -Omega_i e_z). The
# one definition of the spin directions: the mixer's yaw row (eq. 10) is
# U4 = d sum(sigma_i W_i) and the rotors' angular momentum below follows from the same
# signs (docs/model.md §3).
SPIN = (-1.0, 1.0, -1.0, 1.0)


def rotor_momentum_z(omega, jr: float) -> float:
    """Body-z angular momentum of the rotors h_z = sum Jr (-sigma_i) Omega_i (N m s), of the
    rotor speeds (rad/s, m1..m4) and the rotor inertia Jr (kg m^2)."""
    return jr * sum(-s * w for s, w in zip(SPIN, omega))


def _momentum_per_omega_d() -> float:
    """k with h_z = k Jr Omega_d for every rotor speed, from SPIN and omega_d."""
    ks = set()
    for i in range(4):
        unit = [0.0] * 4
        unit[i] = 1.0
        ks.add(rotor_momentum_z(unit, 1.0) / omega_d(unit))
    if len(ks) != 1:
        raise AssertionError(f"the spin signs {SPIN} make h no multiple of Omega_d")
    return ks.pop()


# h = H_PER_OMEGA_D Jr Omega_d e_z (-1 with SPIN above). The body equation is
# I w_dot = -w x (I w) - w x h + tau, so its gyroscopic term is
# -H_PER_OMEGA_D Jr Omega_d (w x e_z) = GYRO_SIGN Jr Omega_d (w x e_z): the plant and the
# LPV model take the sign from here.
H_PER_OMEGA_D = _momentum_per_omega_d()
GYRO_SIGN = -H_PER_OMEGA_D


# -- the checks of a received message --------------------------------------------------
def finite_bounded(values, bound) -> bool:
    """Every value finite and within +-bound (abs(NaN) <= b and abs(inf) <= b are false)."""
    for v in values:
        if not abs(v) <= bound:
            return False
    return True


def check_state(t: float, pos, quat, vb, om):
    """(VehicleState, None) or (None, reason). quat (w, x, y, z); vb body-frame velocity."""
    if not finite_bounded(pos, MAX_POSITION):
        return None, "state: position not finite or absurd"
    if not finite_bounded(vb, MAX_SPEED):
        return None, "state: velocity not finite or absurd"
    if not finite_bounded(om, MAX_RATE):
        return None, "state: body rates not finite or absurd"
    w, x, y, z = quat
    if not (math.isfinite(w) and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return None, "state: orientation not finite"
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if abs(n - 1.0) > 1e-3:
        return None, f"state: orientation quaternion not unit (norm {n:.4g})"
    quat = (w / n, x / n, y / n, z / n)
    R = quat_to_matrix(*quat)
    b0, b1, b2 = vb
    vw = (R[0][0] * b0 + R[0][1] * b1 + R[0][2] * b2,
          R[1][0] * b0 + R[1][1] * b1 + R[1][2] * b2,
          R[2][0] * b0 + R[2][1] * b1 + R[2][2] * b2)
    return VehicleState(t, pos, vw, quat, om), None


def check_rotors(velocity):
    if len(velocity) != 4:
        return None, f"rotor_speeds: expected 4 velocities, got {len(velocity)}"
    if not finite_bounded(velocity, MAX_ROTOR_SPEED):
        return None, "rotor_speeds: not finite or absurd"
    return tuple(velocity), None


def check_reference(t: float, pos, vel, yaw_rate, acc, quat):
    """quat (w, x, y, z), the yaw rotation."""
    if not finite_bounded(pos, MAX_POSITION):
        return None, "reference: position not finite or absurd"
    if not finite_bounded(vel, MAX_SPEED) or not abs(yaw_rate) <= MAX_RATE:
        return None, "reference: velocity not finite or absurd"
    if not finite_bounded(acc, MAX_ACCEL):
        return None, "reference: acceleration not finite or absurd"
    w, x, y, z = quat
    n2 = w * w + x * x + y * y + z * z
    if not (math.isfinite(w) and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)) \
            or n2 < 1e-12:
        return None, "reference: yaw quaternion not finite or zero"
    n = math.sqrt(n2)
    _, _, yaw = quat_to_euler(w / n, x / n, y / n, z / n)
    return Reference(t, pos, vel, acc, yaw, yaw_rate), None


def check_attitude(quat):
    """quat (w, x, y, z) -> ((roll, pitch, yaw), None) or (None, reason)."""
    w, x, y, z = quat
    if not (math.isfinite(w) and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return None, "attitude_setpoint: not finite"
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if abs(n - 1.0) > 1e-3:
        return None, f"attitude_setpoint: quaternion not unit (norm {n:.4g})"
    return quat_to_euler(w / n, x / n, y / n, z / n), None


def check_thrust(u1: float, max_thrust: float):
    if not math.isfinite(u1) or u1 < 0.0 or u1 > 10.0 * max_thrust:
        return None, f"thrust: U1 {u1!r} N not finite, negative or absurd"
    return u1, None


def check_torque(tau, bound: float = 1.0e3):
    if not finite_bounded(tau, bound):
        return None, "torque: not finite or absurd"
    return tuple(tau), None

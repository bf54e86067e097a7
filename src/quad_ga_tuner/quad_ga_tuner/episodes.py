"""Episodes over DDS: a worker owns one graph (plant, reference, a position loop, an
attitude loop) in a ROS domain of its own and scores gain vectors on it through the nodes'
services.

One episode: set the gains on the tuned loop nodes with ``set_parameters_atomically``
(what ``ros2 param set`` uses: all of a node's gains or none), clear both loops' memory
(``<loop>/reset``: integrators, warm starts), restart the plant (``/plant/reset``:
initial state, new episode on a monotonic clock), wait for the plant's status to name the
episode's outcome, and score what the worker's recorder saw. Any failure -- refused gains,
a node that died, an episode that did not end within ``episode_timeout`` -- is a failed
candidate with its reason; ``broken`` says whether the graph failed (then whoever runs the
worker drops it: quad_ga_tuner.episode_task).

A worker can also attach to a graph somebody else started (another machine, since DDS
carries it): ``Worker(domain=N, spawn=False)``.
"""
from __future__ import annotations

import math
import re
import threading
import time
from pathlib import Path

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from quad_ga_tuner.fitness import FitnessSpec, failed, score
from quad_ga_tuner.space import GeneSpace
from quad_bringup.graph import (cpu_s, graph_env, graph_nodes, pick_domain_id, release_domain_id,
                                start_graph, stop_all)
from quad_bringup.preflight import estimator_overrides, merged_values
from quad_bringup.recording import acknowledge
from quad_core.contract import (ATTITUDE_LOOP, DEFAULT_LOOPS, ESTIMATOR, ESTIMATORS, PLANT,
                                POSITION_LOOP, loop_of_node)
from quad_core.lockstep import ENDED, RECORD_WINDOW
from quad_core.node_tools import SpinThread, make_executor
from quad_bringup.recorder import FlightRecorder

FINAL = ENDED            # the plant's outcomes that end an episode (quad_core.lockstep)
# s an attached graph's estimator node has to show up once its plant and loops have
ESTIMATOR_SETTLE_S = 3.0
POLL_S = 0.005           # s between two checks of a condition nothing signals
WATCH_S = 0.05           # s between two looks for a dead node while waiting on an event
# The plant of every graph that flies episodes (spawned here, or by worker_graph): it waits
# for a coordinator's episodes; it runs at most RECORD_WINDOW steps ahead of the worker's
# recorder, as a flight of fly does, so a step the recorder refused or lost (a second
# publisher on a topic) is still in the publishers' replay caches when it is asked for
# again; and it draws no path or markers (nobody watches an episode; in a composed graph
# the drawing was 3-4 % of the container's time: `ros2 param set /plant viz_period 0.1`
# draws a worker's graph for RViz).
EPISODE_PLANT = {"autostart": "false", "record_window": str(RECORD_WINDOW),
                 "viz_period": "0.0"}


def _value(v) -> ParameterValue:
    """A Python value as the rcl parameter of its type (lists of numbers: doubles)."""
    T = ParameterType
    if isinstance(v, bool):
        return ParameterValue(type=T.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=T.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, str):
        return ParameterValue(type=T.PARAMETER_STRING, string_value=v)
    if isinstance(v, (list, tuple)):
        return ParameterValue(type=T.PARAMETER_DOUBLE_ARRAY,
                              double_array_value=[float(x) for x in v])
    return ParameterValue(type=T.PARAMETER_DOUBLE, double_value=float(v))


def graph_pair(domain: int, timeout: float = 30.0) -> tuple:
    """(position, attitude) of the worker graph running in ``domain``, from its node names;
    LookupError if none shows up within ``timeout``."""
    return graph_kind(domain, timeout, settle=0.0)[:2]


def graph_kind(domain: int, timeout: float = 30.0, settle: float = ESTIMATOR_SETTLE_S) -> tuple:
    """(position, attitude, estimator) of the worker graph running in ``domain``, from its
    node names: estimator the one of quad_core.contract.ESTIMATORS whose node
    (quad_bringup.graph.graph_nodes) is in the graph, "" for none. Once the plant and its
    loops show up, the estimator's node has ``settle`` s more to show up (its own process
    may be discovered later). LookupError if no graph shows up within ``timeout``."""
    estimators = {graph_nodes(estimator=e)[-1][2]: e for e in ESTIMATORS}
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("graph_probe", context=ctx)
    try:
        deadline = time.monotonic() + timeout
        settled = None           # when the estimator's node has had its time
        while time.monotonic() < max(deadline, settled or deadline):
            names = set(node.get_node_names())
            loops = [lp for lp in map(loop_of_node, names) if lp is not None]
            pos = [lp.name for lp in loops if lp.role == POSITION_LOOP]
            att = [lp.name for lp in loops if lp.role == ATTITUDE_LOOP]
            if "plant" in names and len(pos) == 1 and len(att) == 1:
                found = [e for n, e in estimators.items() if n in names]
                settled = time.monotonic() + settle if settled is None else settled
                if found or time.monotonic() >= settled:
                    return pos[0], att[0], (found[0] if found else "")
            time.sleep(0.1)
        raise LookupError(f"no worker graph in domain {domain} within {timeout:g} s (no "
                          f"plant with one loop of each role answered)")
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


class _Clock:
    """Where one episode's time goes: wall s per phase (``lap``) and, from the graph
    connected on (``connected``) to the end (``cpu``), the CPU s of the graph's processes
    (spawned graphs only) and of this process. A graph's first episode also gives the
    CPU its processes took to start (``graph_start_cpu_s``)."""

    def __init__(self, worker):
        self.w = worker
        self.out: dict = {}
        self.t = time.monotonic()
        self.cpu0 = (math.nan, math.nan)

    def _cpu(self) -> tuple:
        graph = sum(p.cpu_s() for p in self.w.procs) if self.w.spawn else math.nan
        return graph, cpu_s()

    def lap(self, phase: str) -> None:
        now = time.monotonic()
        self.out[phase] = now - self.t
        self.t = now

    def connected(self) -> None:
        self.cpu0 = self._cpu()
        if not self.w.timed_start:
            self.w.timed_start = True
            self.out["graph_start_cpu_s"] = self.cpu0[0]

    def cpu(self) -> None:
        (g0, s0), (g1, s1) = self.cpu0, self._cpu()
        self.out["graph_cpu_s"], self.out["worker_cpu_s"] = g1 - g0, s1 - s0


class EpisodeError(Exception):
    """An episode could not be flown; the message is the reason. ``broken``: the graph
    failed (a node died, a service or the episode did not answer in time), not the
    candidate."""

    def __init__(self, reason: str, broken: bool = False):
        super().__init__(reason)
        self.broken = broken


class Worker:
    def __init__(self, index: int | str, config: str = "tuned",
                 episode_duration: float = 20.0,
                 episode_timeout: float = 120.0, log_dir: Path | None = None,
                 domain: int | None = None, spawn: bool = True, namespace: str = "",
                 spec: FitnessSpec | None = None, plant_params: dict | None = None,
                 position: str = DEFAULT_LOOPS[POSITION_LOOP],
                 attitude: str = DEFAULT_LOOPS[ATTITUDE_LOOP],
                 space: GeneSpace | None = None, node_params: dict | None = None,
                 compose: bool = True, estimator: str = "", recorded=None):
        """``space``: what a gain vector means (default: the position loop's gains).
        ``node_params``: node -> {parameter: value} given to the graph's nodes at start
        (plant_params are the plant's). ``compose``: the spawned graph's nodes in one
        container process (quad_bringup.container), else one process each.
        ``estimator``: one of quad_core.contract.ESTIMATORS in the graph, the plant's
        sensors on (docs/estimator.md); "" for none. ``recorded``: the flight table's keys
        its recorder takes (quad_bringup.recorder.FlightRecorder; default all)."""
        self.compose = compose
        self.estimator = estimator
        self.index = index
        self.config = config
        self.duration = episode_duration
        self.timeout = episode_timeout
        self.log_dir = log_dir
        self.spawn = spawn
        self.ns = namespace.rstrip("/") + "/" if namespace else ""
        self.spec = spec or FitnessSpec()
        self.plant_params = plant_params or {}
        self.node_params = node_params or {}
        self.nodes = graph_nodes(position, attitude, estimator)
        self._space = space
        self.pair = (position, attitude)
        self.own_domain = domain is None
        self.domain = pick_domain_id() if domain is None else domain
        self.procs: list = []
        self.episodes = 0
        self.episode_start_ns = 0
        self.timing: dict = {}      # the last episode's (run_episode)
        self.timed_start = False    # whether an episode has given the graph's start CPU
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=self.domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"tuner_worker_{index}", context=self.ctx)
        # The step grid the recorder keeps and acknowledges: the plant's control period
        # in this config (an attached graph's is checked before each episode).
        self.period_ns = int(round(merged_values(
            PLANT, config, (), {k: str(v) for k, v in self.plant_params.items()}
        )["control_period"] * 1e9))
        self.rec = FlightRecorder(self.node, self.ns, keys=recorded, period_ns=self.period_ns)
        self.ack = acknowledge(self.node, self.rec, self.period_ns)
        loops = [n for _, _, n in self.nodes[2:]]
        self.cli_params = {n: self.node.create_client(
            SetParametersAtomically, f"/{self.ns}{n}/set_parameters_atomically")
            for _, _, n in self.nodes}
        self.cli_reset = {n: self.node.create_client(Trigger, f"/{self.ns}{n}/reset")
                          for n in loops}
        self.cli_plant = self.node.create_client(Trigger, f"/{self.ns}plant/reset")
        self.executor = make_executor(self.ctx)
        self.executor.add_node(self.node)
        self.spinning = SpinThread(self.executor, self.ctx)
        if spawn:
            self._start_graph()

    @property
    def space(self) -> GeneSpace:
        """What a gain vector means (built when first needed: the position loop's gains)."""
        if self._space is None:
            self._space = GeneSpace.of(*self.pair, "position", self.config)
        return self._space

    @space.setter
    def space(self, space: GeneSpace) -> None:
        self._space = space

    # -- graph -----------------------------------------------------------------------------
    def _start_graph(self) -> None:
        plant = {**EPISODE_PLANT, "command_timeout": "10.0", **self.plant_params}
        logs = self.log_dir / f"worker{self.index}" if self.log_dir else None
        params = {**self.node_params, "plant": plant}
        if self.estimator:       # the plant's sensors on, the estimator on its schedule
            plant = {k: str(v) for k, v in plant.items()}
            params.update({"plant": plant,
                           ESTIMATOR: estimator_overrides(self.config, plant)})
        self.procs = start_graph(self.nodes, self.config, graph_env(self.domain), logs,
                                 params, self.compose)

    def dead(self) -> list:
        return [p.name for p in self.procs if not p.alive()]

    def _wait(self, predicate, timeout: float, what: str, wake: threading.Event | None = None):
        """``predicate()``'s first true value. With ``wake`` (an event set whenever the
        predicate may have turned true: an answer, a status) it is checked at each wake-up,
        and every WATCH_S for a dead node or the deadline; without, every POLL_S."""
        deadline = time.monotonic() + timeout
        while True:
            if wake is not None:
                wake.clear()          # before the check: a later set() ends the wait below
            v = predicate()
            if v:
                return v
            dead = self.dead()
            if dead:
                raise EpisodeError(f"node died: {', '.join(dead)}", broken=True)
            if time.monotonic() > deadline:
                raise EpisodeError(f"timeout: {what} within {timeout:.0f} s", broken=True)
            if wake is None:
                time.sleep(POLL_S)
            else:
                wake.wait(WATCH_S)

    def _call(self, client, request, what: str, attempts: int = 3):
        """Call a service; send the request again if no answer comes (a client can see a
        server before the server can answer it: DDS matches the two directions apart)."""
        if not client.service_is_ready():
            self._wait(client.service_is_ready, 30.0, f"service {what}")
        for i in range(attempts):
            answered = threading.Event()
            fut = client.call_async(request)
            fut.add_done_callback(lambda _: answered.set())
            try:
                self._wait(fut.done, 5.0, f"answer of {what}", answered)
                return fut.result()
            except EpisodeError:
                client.remove_pending_request(fut)
                if i == attempts - 1 or self.dead():
                    raise

    # -- one episode ---------------------------------------------------------------------
    def evaluate(self, gains) -> dict:
        """Score ``gains`` (a vector of ``space``) on one episode; never raises."""
        t0 = time.monotonic()
        try:
            res = self._episode(gains)
        except EpisodeError as e:
            res = {**failed(str(e), self.spec), "broken": e.broken}
        res["wall_s"] = time.monotonic() - t0
        res["worker"] = self.index
        self.episodes += 1
        return res

    def _episode(self, gains) -> dict:
        st, table = self.run_episode(gains)
        t0 = time.monotonic()
        out = score(table, st["outcome"], self.duration, int(st.get("saturated_steps", 0)),
                    self.spec)
        self.timing["score_s"] = time.monotonic() - t0
        out["reason"] = st.get("message", "")
        return out

    def set_params(self, values: dict, what: str = "parameters") -> None:
        """node -> {parameter: value}, each node's set all or nothing; EpisodeError with
        the node's reason if one is refused."""
        for node, params in values.items():
            if not params:
                continue
            req = SetParametersAtomically.Request(parameters=[
                Parameter(name=k, value=_value(v)) for k, v in params.items()])
            r = self._call(self.cli_params[node], req, f"{node} set_parameters_atomically")
            if not r.result.successful:
                raise EpisodeError(f"{what} refused by {node}: {r.result.reason}")

    def run_episode(self, gains=None, params: dict | None = None) -> tuple:
        """Fly one episode of ``episode_duration`` s with ``gains`` (a vector of ``space``;
        None: as the graph is) and ``params`` (node -> {parameter: value}, e.g. the plant's
        seed or the reference's trajectory): (the plant's final status, the flight table).
        EpisodeError when it could not be flown (``broken``: the graph failed).
        ``timing`` says afterwards where the episode's wall time and CPU went."""
        clock = _Clock(self)
        self.timing = clock.out
        # Connected, and the plant's status (latched: sent as it starts) known, whose
        # control period must be the step grid the recorder keeps.
        self._wait(lambda: self.rec.connected() and "control_period" in self.rec.status,
                   60.0, "graph connected")
        self._check_period(self.rec.status)
        clock.lap("connect_s")
        clock.connected()
        if gains is not None:
            try:
                values = self.space.values(gains)
            except ValueError as e:
                raise EpisodeError(f"gains refused: {e}") from None
            self.set_params(values, "gains")
        # Every episode says how long it is: an attached graph has its own config.
        params = dict(params or {})
        params["plant"] = {"duration": float(self.duration), **params.get("plant", {})}
        self.set_params(params)
        for node, cli in self.cli_reset.items():
            if not self._call(cli, Trigger.Request(), f"{node} reset").success:
                raise EpisodeError(f"{node} reset failed")
        self.rec.clear()
        r = self._call(self.cli_plant, Trigger.Request(), "plant reset")
        m = re.match(r"episode (\d+) started at t=([0-9.]+)", r.message)
        if not (r.success and m):
            raise EpisodeError(f"plant reset failed: {r.message}")
        episode = m.group(1)
        clock.lap("setup_s")
        st = self._wait(lambda: (self.rec.status.get("episode") == episode
                                 and self.rec.status.get("outcome") in FINAL
                                 and dict(self.rec.status)),
                        self.timeout, "episode end", self.rec.status_changed)
        clock.lap("flight_s")
        final_ns = int(round(float(st["sim_time"]) * 1e9))
        start_ns = int(round(float(st["episode_start"]) * 1e9))
        # Every step up to the last: the keeper asks for a step this recorder refused or
        # lost (a second publisher on a topic, e.g. a killed node not yet dropped from
        # discovery) again from the publishers' replay caches, up to the last one now.
        try:
            self._wait(lambda: self.rec.keeper.complete(final_ns), 10.0,
                       "every step recorded")
        except EpisodeError as e:
            gaps = self.rec.missing(start_ns, final_ns, self.period_ns)
            what = {k: f"{len(v)} from t={v[0] * 1e-9:.2f} s" for k, v in gaps.items()}
            raise EpisodeError(f"{e}: missing {what}") from None
        clock.lap("record_s")
        self.episode_start_ns = start_ns
        table = self.rec.table(start_ns)
        clock.lap("table_s")
        clock.cpu()
        return st, table

    def _check_period(self, status: dict) -> None:
        """The plant's control period (in its ``status``) must be the recorder's step grid:
        an attached graph of another config cannot fly this worker's episodes (its
        recorder would acknowledge no step), so it is broken."""
        period_ns = int(round(float(status["control_period"]) * 1e9))
        if period_ns != self.period_ns:
            raise EpisodeError(f"the graph's control period is {period_ns * 1e-9:g} s, not "
                               f"{self.period_ns * 1e-9:g} s as in config {self.config}",
                               broken=True)

    def estimation_errors(self) -> dict:
        """The last episode's estimation errors (flight_table.EstimationErrors: the
        estimate against the plant's truth, from 5 s on); {} without a ground truth."""
        return self.rec.estimation_errors(self.episode_start_ns)

    def close(self) -> None:
        stop_all(self.procs, timeout=5.0)
        self.spinning.stop()
        self.node.destroy_node()
        if self.own_domain:
            release_domain_id(self.domain)

"""``./quad bench``: how fast the stack is, printed as figures (no timed assertions).

Writes runs/bench-<time>/bench.json and bench.md:
  1. MPC step (LPV update + solve) for Np in {6, 10, 20}: median and p99 of the condensed
     paths (the default) warm and cold, next to the sparse slack QP alone (``condensed =
     False``, the previous formulation) in the same run, the share of steps each path
     answered, and an unconstrained least-squares solution with numpy as a yardstick;
  2. control cycle at 100 Hz: the lockstep DDS graph against the same objects composed in
     one process, and the in-process step broken down by stage (trajectory, backstepping,
     MPC, plant, the rest of the loop);
  3. 1, 2, 4, 8 vehicles in one graph (namespaces /quadN): wall time per simulated second;
  4. engine throughput, with the machine's core count: a campaign on 1 and 2 workers
     (episodes per minute, where an episode's wall time and CPU go: timing.json's
     breakdown), and the GA: episodes per minute with 1 and 2 workers;
  5. the profile-driven executor choice, before/after in the same run: rclpy's
     SingleThreadedExecutor against the EventsExecutor the nodes use;
  6. message conversions, before/after in the same run: rclpy message objects
     (messages.*_to_msg + serialization, deserialization + *_from_msg) against the
     serialized CDR of quad_core.wire the nodes use, per lockstep message type;
  7. messages per control step over the graph, counted by a raw probe on every topic;
  8. the Fast DDS profile (share/quad_core/config/fastdds.xml), before/after in the same run:
     graph flights with Fast DDS's default reliability timing against the stack's profile,
     interleaved, with the graph's CPU per step (all processes);
  9. the floor: the graph's per-step message pattern (types, sizes, deliveries, read off a
     live flight) through bare rclpy with no control work (floor.py), all in one process,
     laid out as a composed flight (graph | recorder) and as a separate one;
 10. the sim-time nodes' clocks, before/after in the same run: rclpy's /clock subscription
     in the reference and the loops (QUAD_CLOCK=topic) against their step clocks
     (quad_core.step_clock, the default): graph flights separate and composed, in-process,
     and the floor of each mode's own message pattern;
  peer. the peer: RotorPy (test/bench/peer.lock, in its own .venv-peer, made on first use;
     skipped with the reason when it cannot be made) flying its SE3 controller on our
     helix (peer.py), interleaved with composed flights and the in-process loop: the ratio
     composed / RotorPy of real-time factors against issue 20's target (PEER_TARGET).
Section 2 flies the graph three ways in one run, interleaved: separate processes (./quad
fly), composed (./quad fly --compose: one container process), in-process (no ROS).
Options: --quick (shorter runs), --paper (also the paper-preset study), --only N,N (or
the sections as arguments: ``./quad bench peer``, ``./quad bench 2 peer``).
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
from pathlib import Path
import subprocess
import sys
import time

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE.parent / "integration"))

from quad_backstepping.backstepping import BacksteppingController  # noqa: E402
from quad_sim.inprocess import fly as fly_inprocess  # noqa: E402
from quad_mpc.config import MpcConfig  # noqa: E402
from quad_mpc.mpc import LpvMpc, state_weights  # noqa: E402
from quad_sim.plant import Plant  # noqa: E402
from quad_sim.vehicle import PAPER  # noqa: E402
from quad_trajectory.trajectories import Helix  # noqa: E402

TUNED_GAINS = (15.628, 3.652, 7.643, 4.166, 9.129, 3.999)


def tuned_mpc(horizon=10) -> MpcConfig:
    return MpcConfig(ts=0.01, horizon=horizon, control_horizon=5, q=(1e5,) * 3, p=(1e5,) * 3,
                     r=(1.0,) * 3, q_rate=(300.0,) * 3, discretization="zoh")


def record_mpc_inputs(duration=20.0):
    """(euler, rates, setpoint, omega_d) of every step of an in-process flight."""
    calls = []
    m = LpvMpc(tuned_mpc())
    orig = m.update

    def spy(*a):
        calls.append(a)
        return orig(*a)
    m.update = spy
    fly_inprocess(Plant(PAPER), Helix(), BacksteppingController(1.8, 9.81, TUNED_GAINS), m,
                  duration, 0.01)
    return calls


def closed_form(m: LpvMpc, euler, rates, sp, om_d):
    """Unconstrained optimum of the same cost (condensed least squares with numpy)."""
    c = m.cfg
    N, Nu = m.N, m.Nu
    Ad, Bd = m.model((rates[0], rates[1], rates[2], om_d))
    x0 = np.array([euler[0], rates[0], euler[1], rates[1], euler[2], rates[2]])
    xr = np.array([sp[0], 0.0, sp[1], 0.0, sp[2], 0.0])
    ws, wt = state_weights(c)
    Phi = np.zeros((6 * N, 6))
    Gam = np.zeros((6 * N, 3 * Nu))
    A_pow = np.eye(6)
    for k in range(N):
        A_pow = Ad @ A_pow
        Phi[6 * k:6 * k + 6] = A_pow
    for k in range(N):                         # x_{k+1} = sum_j A^(k-j) B u_{min(j,Nu-1)}
        Ak = np.eye(6)
        for j in range(k, -1, -1):
            col = min(j, Nu - 1)
            Gam[6 * k:6 * k + 6, 3 * col:3 * col + 3] += Ak @ Bd
            Ak = Ak @ Ad
    W = np.concatenate([ws] * (N - 1) + [wt])
    H = Gam.T @ (W[:, None] * Gam) + np.diag(np.tile(c.r, Nu))
    g = Gam.T @ (W * (Phi @ x0 - np.tile(xr, N)))
    return -np.linalg.solve(H, g)[:3]


def bench_mpc(calls) -> dict:
    out = {}
    for N in (6, 10, 20):
        res = {}
        for mode in ("warm", "cold", "sparse", "closed_form"):
            cfg = tuned_mpc(N)
            cfg.condensed = mode != "sparse"
            m = LpvMpc(cfg)
            times, paths = [], {}
            for a in calls:
                t0 = time.perf_counter()
                if mode == "closed_form":
                    closed_form(m, *a)
                else:
                    if mode == "cold":
                        qp = m.sparse_qp
                        qp.solver.warm_start(x=np.zeros(qp.nz), y=np.zeros(qp.A.shape[0]))
                        m.condensed_qp.box.warm_start(x=np.zeros(3 * m.Nu),
                                                      y=np.zeros(3 * m.Nu))
                    r = m.update(*a)
                    paths[r.solver] = paths.get(r.solver, 0) + 1
                times.append(time.perf_counter() - t0)
            t = np.array(times) * 1e6
            res[mode] = {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
                         "mean_us": float(np.mean(t))}
            if mode == "warm":
                res["paths"] = {k: v / len(calls) for k, v in sorted(paths.items())}
        res["warm_over_cold"] = res["warm"]["median_us"] / res["cold"]["median_us"]
        res["sparse_over_warm"] = res["sparse"]["median_us"] / res["warm"]["median_us"]
        out[f"Np={N}"] = res
    return out


# The lockstep graph alone: no flight.mcap recording, no path/markers drawing.
BARE = ("--no-record", "--set", "quad_sim.viz_period=0.0")


def fly_graph(duration, tmp: Path, name: str, env=None, extra=()) -> dict:
    cmd = [sys.executable, "-m", "quad_bringup.launcher", "--duration", str(duration),
           "--runs-dir", str(tmp), "--name", name, "--no-plots", "--quiet", *extra]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1800)
    summary = tmp / name / "summary.json"
    if not summary.exists():            # the launcher failed before its run folder was written
        tail = [ln for ln in p.stderr.strip().splitlines() if ln.strip()][-1:] or ["no output"]
        raise RuntimeError(f"fly {name} exited {p.returncode} with no summary.json: {tail[0]}")
    return json.loads(summary.read_text())


class _Timed:
    """Wraps one method of an object and collects its wall times (perf_counter_ns)."""

    def __init__(self, obj, name):
        self.times = []
        inner = getattr(obj, name)

        def timed(*a, **k):
            t0 = time.perf_counter_ns()
            r = inner(*a, **k)
            self.times.append(time.perf_counter_ns() - t0)
            return r
        setattr(obj, name, timed)

    def mean_us(self) -> float:
        return float(np.mean(self.times)) / 1e3 if self.times else 0.0


def stage_breakdown(duration) -> dict:
    """Mean us per control step of each stage of the in-process loop (instrumented run)."""
    plant, traj = Plant(PAPER), Helix()
    bs, mpc = BacksteppingController(1.8, 9.81, TUNED_GAINS), LpvMpc(tuned_mpc())
    stages = {"trajectory": _Timed(traj, "sample"), "backstepping": _Timed(bs, "update"),
              "mpc": _Timed(mpc, "update"), "plant": _Timed(plant, "step")}
    t0 = time.perf_counter_ns()
    fly_inprocess(plant, traj, bs, mpc, duration, 0.01)
    steps = round(duration / 0.01)
    total = (time.perf_counter_ns() - t0) / 1e3 / steps
    out = {k: v.mean_us() for k, v in stages.items()}
    out["rest_of_loop"] = total - sum(out.values())
    out["total"] = total
    return out


def inprocess_flight(duration):
    """(wall s, FlightLog) of the default flight's objects composed in one process."""
    t0 = time.perf_counter()
    log = fly_inprocess(Plant(PAPER), Helix(), BacksteppingController(1.8, 9.81, TUNED_GAINS),
                        LpvMpc(tuned_mpc()), duration, 0.01)
    return time.perf_counter() - t0, log


def bench_cycle(duration, tmp) -> dict:
    walls = []
    for _ in range(3):                  # best of 3: the machine is shared
        wall, log = inprocess_flight(duration)
        walls.append(wall)
    wall_in = min(walls)
    # Median of 3 flights each, interleaved: one flight on a shared machine is noise.
    full, bare, comp = [], [], []
    for i in range(3):
        full.append(fly_graph(duration, tmp, f"cycle{i}"))
        bare.append(fly_graph(duration, tmp, f"cycle_bare{i}", extra=BARE))
        comp.append(fly_graph(duration, tmp, f"cycle_composed{i}", extra=("--compose",)))
    rtf = float(np.median([f["real_time_factor"] for f in full]))
    rtf_bare = float(np.median([f["real_time_factor"] for f in bare]))
    rtf_comp = float(np.median([f["real_time_factor"] for f in comp]))
    s = full[0]
    rtf_in = duration / wall_in
    same = (tmp / "cycle0" / "flight.csv").read_bytes() == \
        (tmp / "cycle_composed0" / "flight.csv").read_bytes()
    return {"duration_s": duration, "graph_rtf": rtf, "graph_ms_per_step": 10.0 / rtf,
            "composed_rtf": rtf_comp, "composed_ms_per_step": 10.0 / rtf_comp,
            "composed_rtf_runs": [f["real_time_factor"] for f in comp],
            "composed_cpu_ms_per_step": float(np.median([f["cpu_ms_per_step"] for f in comp])),
            "composed_over_graph": rtf_comp / rtf, "composed_over_inprocess": rtf_comp / rtf_in,
            "graph_over_inprocess": rtf / rtf_in, "composed_flight_csv_identical": same,
            "graph_rtf_runs": [f["real_time_factor"] for f in full],
            "graph_cpu_ms_per_step": float(np.median([f["cpu_ms_per_step"] for f in full])),
            "graph_bare_rtf": rtf_bare, "graph_bare_ms_per_step": 10.0 / rtf_bare,
            "graph_bare_rtf_runs": [f["real_time_factor"] for f in bare],
            "inprocess_rtf": rtf_in, "inprocess_ms_per_step": 10.0 / rtf_in,
            "middleware_factor": rtf_in / rtf,
            "graph_outcome": s["exit_status"], "inprocess_outcome": log.outcome,
            "stages_us": stage_breakdown(duration)}


def bench_executor(duration, tmp) -> dict:
    """Both executors, separate processes and composed (the container spins all its nodes
    in one executor of the kind make_executor picks)."""
    env = dict(os.environ, QUAD_EXECUTOR="single")
    before = fly_graph(duration, tmp, "single", env)
    after = fly_graph(duration, tmp, "events")
    c_before = fly_graph(duration, tmp, "single_composed", env, ("--compose",))
    c_after = fly_graph(duration, tmp, "events_composed", extra=("--compose",))
    return {"single_threaded_rtf": before["real_time_factor"],
            "events_rtf": after["real_time_factor"],
            "speedup": after["real_time_factor"] / before["real_time_factor"],
            "composed_single_threaded_rtf": c_before["real_time_factor"],
            "composed_events_rtf": c_after["real_time_factor"],
            "composed_speedup": c_after["real_time_factor"] / c_before["real_time_factor"],
            "composed_outcomes": [c_before["exit_status"], c_after["exit_status"]]}


def floor_pattern(tmp, name: str, env=None) -> dict:
    """The graph's per-step message pattern (floor.pattern), read off a live flight run
    with ``env``."""
    import floor
    from quad_bringup.graph import pick_domain_id, release_domain_id
    domain = pick_domain_id()
    fly_cmd = [sys.executable, "-m", "quad_bringup.launcher", "--duration", "600",
               "--runs-dir", str(tmp), "--name", name, "--no-plots", "--quiet",
               "--domain-id", str(domain)]
    flier = subprocess.Popen(fly_cmd, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    try:
        return floor.pattern(domain)
    finally:
        flier.send_signal(2)
        try:
            flier.wait(120)
        except subprocess.TimeoutExpired:
            flier.kill()
            flier.wait(10)
        release_domain_id(domain)


def bench_floor(tmp, cycle: dict | None, steps=2000, runs=3) -> dict:
    """The bare-rclpy floor of the graph's per-step message pattern (floor.py), read off
    a live flight, in three process layouts; medians of ``runs``, interleaved."""
    import floor
    from quad_bringup.graph import graph_nodes
    pat = floor_pattern(tmp, "floor_pattern")
    lays = floor.layouts(pat, [n for _, _, n in graph_nodes()])
    got: dict = {k: [] for k in lays}
    for _ in range(runs):
        for k, lay in lays.items():
            got[k].append(floor.run(pat, lay, steps, in_thread=k in floor.IN_THREAD))
    out = {"pattern": pat, "deliveries_per_step": floor.deliveries(pat),
           "publishes_per_step": len(pat), "layouts": lays,
           "ms_per_step": {k: float(np.median(v)) for k, v in got.items()},
           "ms_per_step_runs": got}
    if cycle:
        out["composed_over_floor"] = cycle["composed_ms_per_step"] / out["ms_per_step"]["composed"]
        out["graph_over_floor"] = cycle["graph_ms_per_step"] / out["ms_per_step"]["separate"]
    return out


# Issue 20's figure for the composed graph: this many times RotorPy's real-time factor.
PEER_TARGET = 5.0


def bench_peer(duration, tmp, runs=3) -> dict:
    """RotorPy's SE3 loop on our helix (peer.py, in .venv-peer) against the composed graph
    and the in-process loop, interleaved: ``runs`` of each in turn, medians. Skipped, with
    the reason, when .venv-peer cannot be made (offline): never a figure without a run."""
    import peer
    py, why = peer.ensure_venv()
    if py is None:
        return {"skipped": why}
    spec = peer.flight_spec(duration)
    load = [os.getloadavg()[0]]
    rotor, comp, inproc = [], [], []
    for i in range(runs):
        rotor.append(peer.fly(py, spec))
        comp.append(fly_graph(duration, tmp, f"peer_composed{i}", extra=("--compose",)))
        wall, log = inprocess_flight(duration)
        inproc.append({"real_time_factor": duration / wall, "outcome": log.outcome})

    def med(runs, key="real_time_factor"):
        return float(np.median([f[key] for f in runs]))
    load.append(os.getloadavg()[0])
    rtf_peer, rtf_comp, rtf_in = med(rotor), med(comp), med(inproc)
    first = rotor[0]
    return {"spec": spec, "duration_s": duration,
            "load_average_1min": load,
            "rotorpy_rtf": rtf_peer, "rotorpy_ms_per_step": med(rotor, "ms_per_step"),
            "rotorpy_cpu_ms_per_step": med(rotor, "cpu_ms_per_step"),
            "rotorpy_rtf_runs": [f["real_time_factor"] for f in rotor],
            "rotorpy": {k: first[k] for k in ("rotorpy", "numpy", "scipy", "python", "vehicle",
                                              "sim_rate_hz", "steps", "sim_s")},
            "rotorpy_exits": [f["exit"] for f in rotor],
            "rotorpy_max_error_after_5s_m": max(f["max_error_after_5s_m"] for f in rotor),
            "composed_rtf": rtf_comp, "composed_ms_per_step": 10.0 / rtf_comp,
            "composed_rtf_runs": [f["real_time_factor"] for f in comp],
            "composed_cpu_ms_per_step": med(comp, "cpu_ms_per_step"),
            "composed_outcomes": [f["exit_status"] for f in comp],
            "inprocess_rtf": rtf_in, "inprocess_rtf_runs": [f["real_time_factor"] for f in inproc],
            "inprocess_outcomes": [f["outcome"] for f in inproc],
            "composed_over_rotorpy": rtf_comp / rtf_peer,
            "inprocess_over_rotorpy": rtf_in / rtf_peer,
            "rotorpy_cpu_over_composed_cpu": med(rotor, "cpu_ms_per_step")
            / med(comp, "cpu_ms_per_step"),
            "target_composed_over_rotorpy": PEER_TARGET,
            "target_met": rtf_comp / rtf_peer >= PEER_TARGET}


CLOCK_MODES = ("topic", "steps")      # quad_core.step_clock: QUAD_CLOCK, before -> after


def bench_clock(duration, tmp, runs=3, steps=2000) -> dict:
    """The sim-time nodes' clocks, before/after in one run: rclpy's /clock subscription in
    the reference and the two loops (QUAD_CLOCK=topic) against their clocks set from the
    steps they take (quad_core.step_clock, the default). Graph flights as ./quad fly runs
    them, separate and composed, interleaved, medians of ``runs``; the same objects in one
    process (best of ``runs``); the floor of each mode's own message pattern (read off a
    live flight of that mode), in the composed and the separate layout, medians of
    ``runs``."""
    import floor
    from quad_bringup.graph import graph_nodes
    base = {k: v for k, v in os.environ.items() if k != "QUAD_CLOCK"}
    envs = {m: dict(base, QUAD_CLOCK=m) for m in CLOCK_MODES}
    kinds = {"separate": (), "composed": ("--compose",)}
    flights = {(k, m): [] for k in kinds for m in CLOCK_MODES}
    for i in range(runs):
        for k, extra in kinds.items():
            for m in CLOCK_MODES:
                flights[k, m].append(fly_graph(duration, tmp, f"clock_{m}_{k}{i}", envs[m],
                                               extra))
    walls = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fly_inprocess(Plant(PAPER), Helix(), BacksteppingController(1.8, 9.81, TUNED_GAINS),
                      LpvMpc(tuned_mpc()), duration, 0.01)
        walls.append(time.perf_counter() - t0)
    rtf_in = duration / min(walls)
    pats = {m: floor_pattern(tmp, f"clock_pattern_{m}", envs[m]) for m in CLOCK_MODES}
    names = [n for _, _, n in graph_nodes()]
    lays = {m: floor.layouts(pats[m], names) for m in CLOCK_MODES}
    got = {(k, m): [] for k in kinds for m in CLOCK_MODES}
    for _ in range(runs):
        for k in kinds:
            for m in CLOCK_MODES:
                got[k, m].append(floor.run(pats[m], lays[m][k], steps,
                                           in_thread=k in floor.IN_THREAD))
    csvs = {(tmp / f"clock_{m}_{k}{i}" / "flight.csv").read_bytes()
            for k in kinds for m in CLOCK_MODES for i in range(runs)}
    out = {"duration_s": duration, "inprocess_rtf": rtf_in,
           "inprocess_ms_per_step": 10.0 / rtf_in, "flight_csv_identical": len(csvs) == 1,
           "outcomes": sorted({f["exit_status"] for v in flights.values() for f in v})}
    for m in CLOCK_MODES:
        o = out[m] = {"deliveries_per_step": floor.deliveries(pats[m]),
                      "clock_subscribers": pats[m][floor.CLOCK]["subscribers"]}
        for k in kinds:
            rtf = float(np.median([f["real_time_factor"] for f in flights[k, m]]))
            fl = float(np.median(got[k, m]))
            o[k] = {"rtf": rtf, "ms_per_step": 10.0 / rtf,
                    "rtf_runs": [f["real_time_factor"] for f in flights[k, m]],
                    "cpu_ms_per_step": float(np.median(
                        [f["cpu_ms_per_step"] for f in flights[k, m]])),
                    "floor_ms_per_step": fl, "floor_ms_per_step_runs": got[k, m],
                    "over_floor": 10.0 / rtf / fl, "over_inprocess": rtf / rtf_in,
                    # CPU s of each process over the flight (the steadiest figure on a
                    # loaded machine), median of the runs.
                    "cpu_s": {p: float(np.median([f["cpu_s"][p] for f in flights[k, m]]))
                              for p in flights[k, m][0]["cpu_s"]}}
    return out


def bench_dds(duration, tmp, runs=3) -> dict:
    """Graph flights as ./quad fly runs them, with an empty Fast DDS profile (its defaults)
    and with the stack's, interleaved; medians of ``runs``. At least 60 s each: the
    defaults cost most once the writers' 1000-sample histories are full (after 10 s)."""
    duration = max(duration, 60.0)
    empty = tmp / "fastdds_defaults.xml"
    empty.write_text('<?xml version="1.0" encoding="UTF-8" ?>\n<dds xmlns="http://www.eprosima'
                     '.com/XMLSchemas/fastRTPS_Profiles"><profiles/></dds>\n')
    env = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(empty))
    before, after = [], []
    for i in range(runs):
        before.append(fly_graph(duration, tmp, f"dds_defaults{i}", env))
        after.append(fly_graph(duration, tmp, f"dds_profile{i}"))

    def med(runs, key):
        return float(np.median([f[key] for f in runs]))
    return {"defaults_rtf": med(before, "real_time_factor"),
            "profile_rtf": med(after, "real_time_factor"),
            "defaults_cpu_ms_per_step": med(before, "cpu_ms_per_step"),
            "profile_cpu_ms_per_step": med(after, "cpu_ms_per_step"),
            "defaults_rtf_runs": [f["real_time_factor"] for f in before],
            "profile_rtf_runs": [f["real_time_factor"] for f in after],
            "profile_cpu_s": after[0]["cpu_s"], "defaults_cpu_s": before[0]["cpu_s"]}


def bench_conversions(n=20000) -> dict:
    """us per message: rclpy message objects (before) against quad_core.wire (after)."""
    from geometry_msgs.msg import QuaternionStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from quad_core.types import AttitudeCommand, Reference, VehicleState
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from quad_core import messages as M
    from quad_core import wire as W

    def per_call(f):
        f()
        t0 = time.perf_counter_ns()
        for _ in range(n):
            f()
        return (time.perf_counter_ns() - t0) / n / 1e3

    st = VehicleState(1.0, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0),
                      (0.01, 0.02, 0.03))
    ref = Reference(1.0, (1.0, 2.0, 3.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), 0.2, 0.0)
    att = AttitudeCommand(1.0, 0.1, -0.2, 0.3, 17.0)
    omega = (340.0, 341.0, 342.0, 343.0)
    stamp = M.ns_to_stamp(1_000_000_000)
    cases = {
        "state (Odometry)": (
            lambda: serialize_message(M.state_to_msg(st, stamp=stamp)),
            lambda b: M.state_from_msg(deserialize_message(b, Odometry)),
            lambda: W.encode_state(10**9, st), W.decode_state),
        "reference (MultiDOFJointTrajectory)": (
            lambda: serialize_message(M.reference_to_msg(ref, stamp=stamp)),
            lambda b: M.reference_from_msg(deserialize_message(b, MultiDOFJointTrajectory)),
            lambda: W.encode_reference(1, 0, ref), W.decode_reference),
        "rotor_speeds (JointState)": (
            lambda: serialize_message(M.rotors_to_msg(1.0, omega, stamp=stamp)),
            lambda b: M.rotors_from_msg(deserialize_message(b, JointState)),
            lambda: W.encode_rotors(10**9, omega, omega), W.decode_rotors),
        "attitude_setpoint (QuaternionStamped)": (
            lambda: serialize_message(M.attitude_to_msg(att, stamp=stamp)),
            lambda b: M.attitude_from_msg(deserialize_message(b, QuaternionStamped)),
            lambda: W.encode_attitude(10**9, 0.1, -0.2, 0.3), W.decode_attitude),
        "torque (WrenchStamped)": (
            lambda: serialize_message(M.wrench_to_msg(1.0, torque=(0.1, 0.2, 0.3),
                                                      stamp=stamp)),
            lambda b: M.torque_from_msg(deserialize_message(b, WrenchStamped)),
            lambda: W.encode_wrench(10**9, torque=(0.1, 0.2, 0.3)), W.decode_torque),
    }
    out = {}
    for name, (enc_typed, dec_typed, enc_wire, dec_wire) in cases.items():
        b_typed, b_wire = enc_typed(), enc_wire()
        out[name] = {"typed_encode_us": per_call(enc_typed),
                     "typed_decode_us": per_call(lambda d=dec_typed, b=b_typed: d(b)),
                     "wire_encode_us": per_call(enc_wire),
                     "wire_decode_us": per_call(lambda d=dec_wire, b=b_wire: d(b))}
    return out


def bench_messages(duration, tmp) -> dict:
    """Messages per control step on each topic of one flight (raw probe: no decoding)."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from harness import Graph, wait_for
    from quad_bringup import bag
    from quad_core import messages as M
    from quad_core.contract import STEPPED
    from quad_core.qos import QOS_LATCHED, QOS_PUB
    g = Graph(tmp / "messages")
    try:
        status = {}
        g.node.create_subscription(DiagnosticStatus, "status", lambda m: status.update(
            {kv.key: kv.value for kv in m.values}), QOS_LATCHED)
        g.start_stack(plant={"duration": duration, "autostart": "false"})
        topics = {bag.resolve(t): M.message_type(t) for t in STEPPED}
        counts = dict.fromkeys(topics, 0)
        subs = []
        for t, ty in topics.items():
            subs.append(g.node.create_subscription(
                ty, t, lambda m, t=t: counts.__setitem__(t, counts[t] + 1), QOS_PUB,
                raw=True))
        g.begin(subs)
        wait_for(lambda: status.get("outcome") == "finished", 600, "episode end")
        time.sleep(1.0)
        steps = int(status["steps"])
        subscribers = {t: g.node.count_subscribers(t) - 1 for t in topics}   # minus probe
        return {"steps": steps,
                "per_step": {t: c / steps for t, c in counts.items()},
                "subscribers_in_graph": subscribers,
                "publishes_per_step": sum(counts.values()) / steps,
                "deliveries_per_step": sum(counts[t] * subscribers[t] for t in topics) / steps}
    finally:
        g.close()


def bench_scale(duration, counts, tmp) -> dict:
    from diagnostic_msgs.msg import DiagnosticStatus
    from harness import Graph, wait_for
    from quad_core.qos import QOS_LATCHED
    from std_srvs.srv import Trigger
    out = {}
    for n in counts:
        g = Graph(tmp / f"scale{n}")
        try:
            status = {}
            for i in range(1, n + 1):
                ns = f"/quad{i}"
                g.node.create_subscription(
                    DiagnosticStatus, f"{ns}/status",
                    lambda m, ns=ns: status.__setitem__(ns, {kv.key: kv.value
                                                             for kv in m.values}), QOS_LATCHED)
                g.start_stack(plant={"duration": duration, "autostart": "false"},
                              namespace=ns)
            # Each plant publishes its own /quadN/clock (graph.node_args remaps it).
            clients = []
            for i in range(1, n + 1):
                cli = g.node.create_client(Trigger, f"/quad{i}/plant/reset")
                wait_for(cli.service_is_ready, 120, f"quad{i} plant")
                clients.append(cli)
            wait_for(lambda: all(p.alive() for p in g.procs), 5, "nodes up")
            time.sleep(2.0 + 0.5 * n)   # bench only: let discovery settle before timing
            t0 = time.perf_counter()
            for cli in clients:
                cli.call_async(Trigger.Request())
            wait_for(lambda: len(status) == n and all(
                s.get("outcome") == "finished" and s.get("episode") == "1"
                for s in status.values()), 600, "all vehicles finished", poll=0.05)
            wall = time.perf_counter() - t0
            out[str(n)] = {"wall_s": wall, "wall_per_sim_s": wall / duration,
                           "wall_per_sim_s_per_vehicle": wall / duration / n}
        finally:
            g.close()
    return out


def bench_ga(tmp, episodes=6) -> dict:
    """Episodes per minute with 1 and 2 workers, their graphs composed (the tuner's
    default) and one process per node; same seed, so the same best gains both ways."""
    out = {}
    for w in (1, 2):
        for compose in ("true", "false"):
            d = tmp / f"ga{w}_{'composed' if compose == 'true' else 'separate'}"
            cmd = [sys.executable, "-m", "quad_ga_tuner.tuner_node", "--episodes",
                   str(episodes), "--workers", str(w), "--episode-duration", "10",
                   "--output-dir", str(d), "--compose", compose]
            subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
            run = next(d.glob("*-tune"))
            s = json.loads((run / "summary.json").read_text())
            out[f"{w}_workers_{d.name.split('_')[1]}"] = {
                "episodes_per_minute": s["episodes_per_minute"], "episode_s_simulated": 10.0,
                "gains": (run / "gains.yaml").read_text()}
        c, p = out[f"{w}_workers_composed"], out[f"{w}_workers_separate"]
        c["over_separate"] = c["episodes_per_minute"] / p["episodes_per_minute"]
        c["same_gains"] = c["gains"] == p["gains"]
    return out


THROUGHPUT_CAMPAIGN = ["--pairs", "backstepping+mpc", "--trajectories", "hover",
                       "--conditions", "nominal", "--duration", "10", "--no-plots"]
TABLES = ("comparison.md", "comparison.json", "episodes.json")


def bench_campaign(tmp, seeds=8, cmd=None) -> dict:
    """A campaign of ``seeds`` 10 s hover episodes (composed graphs, the default) on 1 and
    on 2 engine workers, one after the other: episodes per minute, the breakdown of its
    timing.json (wall s per phase, CPU s per episode of the graph, the engine worker and
    the coordinator), and whether both wrote the same table. ``cmd``: the compare command
    (default: this checkout's)."""
    cmd = cmd or [sys.executable, "-m", "quad_ga_tuner.compare"]
    out: dict = {"cpus": os.cpu_count(), "seeds": seeds}
    runs = {}
    for w in (1, 2):
        d = tmp / f"campaign{w}"
        p = subprocess.run([*cmd, *THROUGHPUT_CAMPAIGN, "--seeds", str(seeds), "--workers",
                            str(w), "--output-dir", str(d)], capture_output=True, text=True,
                           timeout=1800)
        run = Path(p.stdout.strip().splitlines()[-1]) if p.stdout.strip() else None
        if p.returncode != 0 or run is None:
            out[f"{w}_workers"] = {"error": p.stderr[-2000:]}
            continue
        runs[w] = run
        t = json.loads((run / "timing.json").read_text())
        b = t.get("breakdown", {})
        cpu = b.get("cpu_per_episode_s", {})
        total = sum(v for v in cpu.values() if v is not None) if cpu else None
        out[f"{w}_workers"] = {
            "episodes_per_minute": t["episodes_per_minute"], "campaign_s": t["campaign_s"],
            "breakdown": b, "cpu_per_episode_s": total,
            # CPU-bound ceiling of this machine: all its cores at that CPU per episode
            "cpu_bound_episodes_per_minute": (60.0 * os.cpu_count() / total
                                              if total else None)}
    if len(runs) == 2:
        one, two = out["1_workers"], out["2_workers"]
        out["two_over_one"] = two["episodes_per_minute"] / one["episodes_per_minute"]
        out["same_tables"] = all((runs[1] / f).read_bytes() == (runs[2] / f).read_bytes()
                                 for f in TABLES)
    return out


def markdown(r: dict) -> str:
    L = ["# ./quad bench", ""]
    mc = r.get("machine", {})
    if mc:
        L += [f"Machine: {mc.get('cpus')} cores, {mc.get('cpu_model') or 'CPU model unknown'}.",
              ""]
    if "mpc" in r:
        L += ["## MPC step (LPV update + solve), tuned weights, 100 Hz flight inputs", "",
              ("| Np | condensed, warm median / p99 / mean (us) | cold median / p99 (us) "
               "| sparse QP only (before) median / p99 (us) | numpy least squares (us) "
               "| steps: closed form / condensed OSQP / sparse |"),
              "|---|---|---|---|---|---|"]
        for k, v in r["mpc"].items():
            pa = v.get("paths", {})
            L.append(f"| {k[3:]} | {v['warm']['median_us']:.0f} / {v['warm']['p99_us']:.0f} / "
                     f"{v['warm']['mean_us']:.0f} | "
                     f"{v['cold']['median_us']:.0f} / {v['cold']['p99_us']:.0f} | "
                     f"{v['sparse']['median_us']:.0f} / {v['sparse']['p99_us']:.0f} | "
                     f"{v['closed_form']['median_us']:.0f} | "
                     f"{pa.get('closed_form', 0):.0%} / {pa.get('osqp_condensed', 0):.0%} / "
                     f"{pa.get('osqp', 0):.0%} |")
        L.append("")
    if "cycle" in r:
        c = r["cycle"]
        L += ["## Control cycle at 100 Hz (graph: median of 3 flights)", "",
              "| | real-time factor | ms per step |",
              "|---|---|---|",
              (f"| lockstep DDS graph (5 processes), default: recording, path/markers | "
               f"{c['graph_rtf']:.1f} | {c['graph_ms_per_step']:.2f} (CPU, all processes: "
               f"{c['graph_cpu_ms_per_step']:.2f}) |"),
              (f"| the graph alone (--no-record, viz_period 0) | {c['graph_bare_rtf']:.1f} | "
               f"{c['graph_bare_ms_per_step']:.2f} |"),
              (f"| composed graph (--compose: one container process + the recorder) | "
               f"{c['composed_rtf']:.1f} | {c['composed_ms_per_step']:.2f} (CPU, all "
               f"processes: {c['composed_cpu_ms_per_step']:.2f}) |"),
              f"| same objects in one process, no ROS | {c['inprocess_rtf']:.1f} | "
              f"{c['inprocess_ms_per_step']:.2f} |",
              f"| middleware factor | {c['middleware_factor']:.1f}x | |", "",
              (f"Ratios (real-time factors): composed / separate {c['composed_over_graph']:.2f}, "
               f"composed / in-process {c['composed_over_inprocess']:.3f}, separate / "
               f"in-process {c['graph_over_inprocess']:.3f}; composed flight.csv identical "
               f"to the separate one: {c['composed_flight_csv_identical']}."), ""]
        st = c.get("stages_us")
        if st:
            L += ["In-process step by stage (mean us, instrumented run):", "",
                  ("| trajectory | backstepping | MPC | plant (RK4, 4 x 2.5 ms) | rest of loop "
                   "| total |"), "|---|---|---|---|---|---|",
                  (f"| {st['trajectory']:.1f} | {st['backstepping']:.1f} | {st['mpc']:.1f} | "
                   f"{st['plant']:.1f} | {st['rest_of_loop']:.1f} | {st['total']:.1f} |"), ""]
    if "peer" in r:
        pe = r["peer"]
        L += ["## The peer: RotorPy's SE3 loop on the same helix", ""]
        if "skipped" in pe:
            L += [f"Skipped: {pe['skipped']}", ""]
        else:
            rp, sp = pe["rotorpy"], pe["spec"]

            def runs(key, digits=2):
                return ", ".join(f"{v:.{digits}f}" for v in pe[key])
            L += [(f"{pe['duration_s']:g} s of our helix (radius {sp['helix']['radius']:g} m, "
                   f"period {sp['helix']['period']:g} s, climb {sp['helix']['climb_rate']:g} "
                   f"m/s) from {tuple(sp['initial_position'])}, control at "
                   f"{1 / sp['control_period']:g} Hz; RotorPy {rp['rotorpy']} "
                   f"({rp['vehicle']}, its SE3Control, {rp['steps']} steps at "
                   f"{rp['sim_rate_hz']:g} Hz, exits "
                   f"{', '.join(sorted(set(pe['rotorpy_exits'])))}, "
                   f"max position error after 5 s {pe['rotorpy_max_error_after_5s_m']:.3f} m). "
                   "Medians of 3, interleaved; load average "
                   f"{pe['load_average_1min'][0]:.1f} before, "
                   f"{pe['load_average_1min'][1]:.1f} after."), "",
                  "| | real-time factor (runs) | ms per step |", "|---|---|---|",
                  (f"| RotorPy: Environment.run, SE3Control, solve_ivp | {pe['rotorpy_rtf']:.2f} "
                   f"({runs('rotorpy_rtf_runs')}) | {pe['rotorpy_ms_per_step']:.2f} (CPU "
                   f"{pe['rotorpy_cpu_ms_per_step']:.2f}) |"),
                  (f"| composed graph (--compose) | {pe['composed_rtf']:.2f} "
                   f"({runs('composed_rtf_runs')}) | {pe['composed_ms_per_step']:.2f} (CPU "
                   f"{pe['composed_cpu_ms_per_step']:.2f}) |"),
                  (f"| same objects in one process, no ROS | {pe['inprocess_rtf']:.1f} "
                   f"({runs('inprocess_rtf_runs', 1)}) | {10.0 / pe['inprocess_rtf']:.2f} |"), "",
                  (f"Composed / RotorPy: **{pe['composed_over_rotorpy']:.2f}x** (target "
                   f"{pe['target_composed_over_rotorpy']:g}x: "
                   f"{'met' if pe['target_met'] else 'not met'}); in-process / RotorPy "
                   f"{pe['inprocess_over_rotorpy']:.1f}x; CPU per step, RotorPy / composed "
                   f"(all its processes): {pe['rotorpy_cpu_over_composed_cpu']:.2f}x."), ""]
    if "executor" in r:
        e = r["executor"]
        L += ["## Profile-driven pass: executor", "",
              "| executor | real-time factor |", "|---|---|",
              f"| rclpy SingleThreadedExecutor (before) | {e['single_threaded_rtf']:.2f} |",
              f"| rclpy EventsExecutor (after) | {e['events_rtf']:.2f} |",
              f"| speed-up | {e['speedup']:.2f}x |", ""]
        if "composed_events_rtf" in e:
            L[-1:] = [f"| composed: SingleThreadedExecutor | "
                      f"{e['composed_single_threaded_rtf']:.2f} |",
                      f"| composed: EventsExecutor | {e['composed_events_rtf']:.2f} |",
                      f"| composed speed-up | {e['composed_speedup']:.2f}x |", ""]
    if "dds" in r:
        d = r["dds"]
        L += ["## Profile-driven pass: Fast DDS reliability timing (median of 3, interleaved)",
              "", "| Fast DDS profile | real-time factor | graph CPU ms per step |", "|---|---|---|",
              (f"| defaults (before) | {d['defaults_rtf']:.1f} | "
               f"{d['defaults_cpu_ms_per_step']:.2f} |"),
              (f"| share/quad_core/config/fastdds.xml (after) | {d['profile_rtf']:.1f} | "
               f"{d['profile_cpu_ms_per_step']:.2f} |"), "",
              "CPU s per process over one flight (after): " + ", ".join(
                  f"{k} {v:.2f}" for k, v in d["profile_cpu_s"].items()), ""]
    if "conversions" in r:
        L += ["## Message conversions (us per message, same run)", "",
              ("| message | rclpy objects: build + serialize | deserialize + check "
               "| quad_core.wire: encode | decode + check |"), "|---|---|---|---|---|"]
        for k, v in r["conversions"].items():
            L.append(f"| {k} | {v['typed_encode_us']:.1f} | {v['typed_decode_us']:.1f} | "
                     f"{v['wire_encode_us']:.1f} | {v['wire_decode_us']:.1f} |")
        L.append("")
    if "messages" in r:
        m = r["messages"]
        L += ["## Messages per control step over the graph", "",
              "| topic | per step | subscribers in the graph |", "|---|---|---|"]
        for t, v in m["per_step"].items():
            L.append(f"| {t} | {v:.2f} | {m['subscribers_in_graph'][t]} |")
        L += [f"| **all** | **{m['publishes_per_step']:.2f} publishes** | "
              f"**{m['deliveries_per_step']:.1f} deliveries** |", ""]
    if "floor" in r:
        f = r["floor"]
        L += ["## The floor: the graph's message pattern through bare rclpy (median of 3)", "",
              (f"{f['publishes_per_step']} publishes, {f['deliveries_per_step']} deliveries "
               f"per step (read off a live flight), no control work."), "",
              "| layout | processes | ms per step |", "|---|---|---|"]
        for k, v in f["ms_per_step"].items():
            L.append(f"| {k} | {len(f['layouts'][k])} | {v:.3f} |")
        if "composed_over_floor" in f:
            L += ["", (f"Graph / floor of the same layout (ms per step): composed "
                       f"{f['composed_over_floor']:.2f}, separate {f['graph_over_floor']:.2f}.")]
        L.append("")
    if "clock" in r:
        c = r["clock"]
        L += [("## Sim-time clocks: rclpy's /clock subscription (QUAD_CLOCK=topic) -> the "
               "step clock (default), one run, medians of 3"), "",
              ("| | /clock subscribers | deliveries per step | separate: RTF, ms per step "
               "(CPU) | floor ms | / floor | composed: RTF, ms per step (CPU) | floor ms "
               "| / floor | composed / in-process |"),
              "|---|---|---|---|---|---|---|---|---|---|"]
        for m in CLOCK_MODES:
            o, s_, k_ = c[m], c[m]["separate"], c[m]["composed"]
            L.append(f"| {m} | {', '.join(o['clock_subscribers'])} | "
                     f"{o['deliveries_per_step']} | {s_['rtf']:.2f}, {s_['ms_per_step']:.2f} "
                     f"({s_['cpu_ms_per_step']:.2f}) | {s_['floor_ms_per_step']:.3f} | "
                     f"{s_['over_floor']:.2f} | {k_['rtf']:.2f}, {k_['ms_per_step']:.2f} "
                     f"({k_['cpu_ms_per_step']:.2f}) | {k_['floor_ms_per_step']:.3f} | "
                     f"{k_['over_floor']:.2f} | {k_['over_inprocess']:.3f} |")
        L += ["", "CPU s per process over one flight (median): " + "; ".join(
            f"{m} {k}: " + ", ".join(f"{p} {v:.2f}" for p, v in c[m][k]["cpu_s"].items())
            for k in ("separate", "composed") for m in CLOCK_MODES)]
        L += ["", (f"In-process: RTF {c['inprocess_rtf']:.1f}, "
                   f"{c['inprocess_ms_per_step']:.3f} ms per step. Every flight.csv "
                   f"identical: {c['flight_csv_identical']}; outcomes {c['outcomes']}."), ""]
    if "scale" in r:
        L += ["## Vehicles in one graph", "", "| vehicles | wall s per sim s | per vehicle |",
              "|---|---|---|"]
        for k, v in r["scale"].items():
            L.append(f"| {k} | {v['wall_per_sim_s']:.3f} | {v['wall_per_sim_s_per_vehicle']:.3f} |")
        L.append("")
    if "ga" in r:
        L += ["## GA throughput (10 s episodes over DDS, same seed)", "",
              "| workers | graphs | episodes/min | composed / separate | same best gains |",
              "|---|---|---|---|---|"]
        for k, v in r["ga"].items():
            w, how = k.split("_")[0], k.split("_")[-1]
            ratio = f"{v['over_separate']:.2f}" if "over_separate" in v else ""
            same = str(v["same_gains"]) if "same_gains" in v else ""
            L.append(f"| {w} | {how} | {v['episodes_per_minute']:.1f} | {ratio} | {same} |")
        L.append("")
    if "campaign" in r:
        c = r["campaign"]
        L += [f"## Campaign throughput ({c['seeds']} x 10 s hover episodes, composed graphs; "
              f"{c['cpus']} cores)", "",
              ("| workers | episodes/min | graph start (s) | wall s per episode: setup / "
               "flight / record + table + score / other | CPU s per episode: graph / "
               "engine worker / coordinator | CPU-bound ceiling (episodes/min) |"),
              "|---|---|---|---|---|---|"]
        for w in (1, 2):
            v = c.get(f"{w}_workers", {})
            if "error" in v or not v:
                L.append(f"| {w} | failed | | | | |")
                continue
            b, m = v["breakdown"], v["breakdown"].get("mean_s", {})
            cpu = b.get("cpu_per_episode_s", {})
            rest = sum(m.get(k, 0.0) for k in ("record_s", "table_s", "score_s"))
            L.append(f"| {w} | {v['episodes_per_minute']:.1f} | {b.get('graph_start_s') or 0:.2f} "
                     f"| {m.get('setup_s', 0):.3f} / {m.get('flight_s', 0):.3f} / {rest:.3f} / "
                     f"{m.get('other_s', 0):.3f} | {cpu.get('graph') or 0:.2f} / "
                     f"{cpu.get('engine_worker') or 0:.2f} / {cpu.get('coordinator') or 0:.2f} "
                     f"| {v['cpu_bound_episodes_per_minute'] or 0:.0f} |")
        if "two_over_one" in c:
            L += ["", (f"2 workers / 1 worker: {c['two_over_one']:.2f}; the same table on both: "
                       f"{c['same_tables']}. The ceiling is the cores times 60 over the CPU s "
                       f"per episode (docs/cluster.md).")]
        L.append("")
    if "paper" in r:
        L += ["## Paper preset (in-process, 200 s)", "", r["paper"], ""]
    return "\n".join(L)


# The sections in the order they run: (section, what it measures, its key in bench.json,
# its function of (flight duration, --quick, run folder, the results so far)); section 4
# has two parts.
PLAN = (
    ("1", "MPC step", "mpc", lambda d, q, o, r: bench_mpc(record_mpc_inputs(d))),
    ("2", "control cycle", "cycle", lambda d, q, o, r: bench_cycle(d, o)),
    ("5", "executor", "executor", lambda d, q, o, r: bench_executor(d, o)),
    ("8", "Fast DDS profile", "dds", lambda d, q, o, r: bench_dds(d, o)),
    ("6", "message conversions", "conversions", lambda d, q, o, r: bench_conversions()),
    ("7", "messages per step", "messages",
     lambda d, q, o, r: bench_messages(5.0 if q else 10.0, o)),
    ("3", "vehicles in one graph", "scale",
     lambda d, q, o, r: bench_scale(5.0 if q else 10.0, (1, 2, 4, 8), o)),
    ("9", "bare-rclpy floor", "floor", lambda d, q, o, r: bench_floor(o, r.get("cycle"))),
    ("peer", "the peer (RotorPy)", "peer", lambda d, q, o, r: bench_peer(d, o)),
    ("10", "sim-time clocks (/clock subscriptions against step clocks)", "clock",
     lambda d, q, o, r: bench_clock(d, o)),
    ("4", ("campaign throughput", "GA throughput"), ("campaign", "ga"),
     (lambda d, q, o, r: bench_campaign(o, 4 if q else 8),
      lambda d, q, o, r: bench_ga(o, 4 if q else 6))),
)
SECTIONS = tuple(sorted((p[0] for p in PLAN), key=lambda s: s.zfill(3)))  # 1..10, peer


def machine() -> dict:
    """Cores and CPU model of this machine (the figures hold for it only)."""
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpus": os.cpu_count(), "cpu_model": model}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--paper", action="store_true")
    ap.add_argument("sections", nargs="*", metavar="SECTION",
                    help=f"sections to run (as --only): {', '.join(SECTIONS)}")
    ap.add_argument("--only", default=",".join(SECTIONS))
    ap.add_argument("--runs-dir", default="runs")
    a = ap.parse_args(argv)
    only = set(a.sections) if a.sections else set(a.only.split(","))
    if only - set(SECTIONS):
        ap.error(f"no section {', '.join(sorted(only - set(SECTIONS)))} "
                 f"(the sections: {', '.join(SECTIONS)})")
    out = Path(a.runs_dir) / dt.datetime.now().strftime("bench-%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    dur = 10.0 if a.quick else 20.0
    r: dict = {"machine": machine()}
    say = lambda *x: print(*x, file=sys.stderr, flush=True)  # noqa: E731
    for sec, what, key, fn in PLAN:          # in the order they run
        if sec in only:
            for k, f, w in ([(key, fn, what)] if isinstance(key, str)
                            else zip(key, fn, what)):
                say(f"bench: {w}")
                r[k] = f(dur, a.quick, out, r)
    if a.paper:
        import paper_preset
        r["paper"] = paper_preset.main()
    (out / "bench.json").write_text(json.dumps(r, indent=2) + "\n")
    md = markdown(r)
    (out / "bench.md").write_text(md + "\n")
    print(md)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

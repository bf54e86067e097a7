"""flight.mcap over the real graph: every topic, its schema, raw CDR that decodes, simulated
log times, latched topics, the flight table rebuilt from it, the figures; and the plant's
path and markers for RViz/Foxglove.

Flights run through the launcher as test_fly.py does (own ROS domain, localhost discovery,
SIGINT shutdown, exit codes in summary.json); every wait has a timeout, no assertion is
on time."""
from __future__ import annotations

import math
import signal
import subprocess
import sys
from collections import Counter, defaultdict
from types import SimpleNamespace

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rcl_interfaces.srv import DescribeParameters, SetParameters

from harness import wait_for
from quad_bringup import bag
from quad_core.contract import STEPPED, publishers
from quad_bringup.recorder import read_csv, write_csv
from flights import cpu_hogs, fly, launch, summary
from harness import double_param

DURATION = 3.0
PERIOD_NS = 10_000_000
PATH_LENGTH = 12          # < the 31 poses of a 3 s flight at viz_period 0.1: the path is cut
GRAPH_TOPICS = {"/clock", "/episode_time", "/state", "/ground_truth", "/rotor_speeds",
                "/reference", "/reference_path", "/attitude_setpoint", "/thrust", "/torque",
                "/status", "/diagnostics", "/path", "/markers", "/rosout", "/parameter_events"}
# The stepped topics of this (the default) graph: no sensors' without the estimator.
LOCKSTEP = tuple(bag.resolve(t) for t in STEPPED if t in publishers())


def read_all(path):
    """(header, summary, [(topic, log_time, raw bytes, decoded)]) in file order."""
    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        out = [(ch.topic, m.log_time, m.data, d)
               for _, ch, m, d in r.iter_decoded_messages(log_time_order=False)]
        return r.get_header(), r.get_summary(), out


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rec")
    p, run, s = fly(tmp, "rec", "--duration", str(DURATION), "--record",
                    "--set", f"quad_sim.path_length={PATH_LENGTH}")
    assert p.returncode == 0, p.stderr
    assert s["exit_status"] == "finished" and set(s["node_exit_codes"].values()) == {0}
    header, summary, msgs = read_all(run / "flight.mcap")
    return SimpleNamespace(run=run, s=s, header=header, summary=summary, msgs=msgs)


def final_status(msgs, ns=""):
    st = [d for t, _, _, d in msgs if t == f"{ns}/status"][-1]
    return {kv.key: kv.value for kv in st.values}


def test_every_topic_of_the_graph_with_its_schema(flight):
    f = flight
    assert f.header.profile == "ros2"
    chans = {c.topic: c for c in f.summary.channels.values()}
    assert GRAPH_TOPICS <= set(chans), GRAPH_TOPICS - set(chans)
    assert f.s["mcap_topics"] == len(chans) and f.s["mcap_problems"] == []
    assert f.s["mcap_skipped_topics"] == {}
    for topic, c in chans.items():
        assert c.message_encoding == "cdr"
        schema = f.summary.schemas[c.schema_id]
        text = schema.data.decode()
        assert schema.encoding == "ros2msg" and text.strip(), topic
        assert schema.name.count("/msg/") == 1, schema.name
        lines = text.split("\n")
        for i, line in enumerate(lines):
            if line.startswith("MSG: "):
                assert lines[i - 1] == "=" * 80
        assert "offered_qos_profiles" in c.metadata
    types = {t: f.summary.schemas[c.schema_id].name for t, c in chans.items()}
    # Every topic of the contract in this graph (the sensors' only with the estimator)
    # crossed the graph with the contract's type, and every stamped one (replays aside) in
    # the contract's frame.
    from quad_core.contract import TOPICS
    for topic in TOPICS:
        if topic.name not in publishers():
            continue
        name = "/" + topic.name
        assert name in chans, f"{name} is missing from the recording"
        assert types[name] == topic.type, (name, types[name])
    frames = {}
    for t, _, _, d in f.msgs:
        if t in chans and hasattr(d, "header"):
            frames.setdefault(t, set()).add(d.header.frame_id)
    for topic in TOPICS:
        if topic.frame and "/" + topic.name in frames:
            assert frames["/" + topic.name] == {topic.frame}, topic.name
    assert {"/state", "/reference", "/attitude_setpoint", "/thrust", "/torque"} <= set(frames)
    assert "durability: transient_local" in chans["/status"].metadata["offered_qos_profiles"]


def test_every_message_decodes_and_is_logged_at_simulated_time(flight):
    f = flight
    assert len(f.msgs) == f.s["mcap_messages"] == f.summary.statistics.message_count
    assert all(d is not None for _, _, _, d in f.msgs)
    times = [lt for _, lt, _, _ in f.msgs]
    assert times == sorted(times)                       # written in log-time order
    for topic, lt, _, d in f.msgs:
        if topic == "/clock":
            assert lt == d.clock.sec * 10**9 + d.clock.nanosec
        elif topic in LOCKSTEP or topic in ("/path", "/reference_path"):
            assert lt == d.header.stamp.sec * 10**9 + d.header.stamp.nanosec, topic
        elif topic == "/markers":
            assert lt == d.markers[0].header.stamp.sec * 10**9 + \
                d.markers[0].header.stamp.nanosec
    assert f.summary.statistics.message_end_time == int(DURATION * 1e9)


def test_message_counts_follow_the_lockstep_contract(flight):
    """The plant publishes the tick of t_0 at the episode start and one per step after the
    commands, and sends an unanswered tick again (counted in its status as resent_ticks; a
    discovery race at the start can cost one);
    every other lockstep topic answers each stamp once: one stamp per step plus t_0."""
    f = flight
    st = final_status(f.msgs)
    assert st["outcome"] == "finished"
    steps, resent = int(st["steps"]), int(st["resent_ticks"])
    start_ns = round(float(st["episode_start"]) * 1e9)
    assert steps == round(DURATION * 1e9 / PERIOD_NS)
    count = Counter(t for t, lt, _, _ in f.msgs if lt >= start_ns)
    for topic in ("/clock", "/state", "/rotor_speeds"):
        assert count[topic] == steps + 1 + resent, (topic, count[topic], resent)
    # episode_time: t_0 and t_1 at the start, t_(k+1) with each state but the last; a
    # re-sent tick announces its own time and the next one again (the trajectory may have
    # missed either), so two per re-send.
    assert count["/episode_time"] == steps + 1 + 2 * resent, (count["/episode_time"], resent)
    stamps = defaultdict(set)
    for t, lt, _, _ in f.msgs:
        if t in LOCKSTEP and lt >= start_ns:
            stamps[t].add(lt)
    expected = {start_ns + k * PERIOD_NS for k in range(steps + 1)}
    for topic in LOCKSTEP:
        assert stamps[topic] == expected, topic
    # Raw bytes: a re-sent tick is the same message again.
    by_stamp = defaultdict(set)
    for t, lt, raw, _ in f.msgs:
        if t == "/state":
            by_stamp[lt].add(raw)
    assert all(len(v) == 1 for v in by_stamp.values())


def test_latched_topics_are_captured(flight):
    f = flight
    paths = [d for t, _, _, d in f.msgs if t == "/reference_path"]
    assert len(paths) == 1 and len(paths[0].poses) == 401
    assert paths[0].header.frame_id == "world"
    status = [d for t, _, _, d in f.msgs if t == "/status"]
    assert status[0].message in ("waiting for controllers", "running")   # latched at start
    assert final_status(f.msgs)["outcome"] == "finished"
    assert any(t == "/rosout" for t, _, _, _ in f.msgs)


def test_the_table_rebuilt_from_the_mcap_is_flight_csv(flight, tmp_path):
    f = flight
    table, _ = bag.read_table(f.run / "flight.mcap")
    csv = read_csv(f.run / "flight.csv")
    assert table.shape == csv.shape == (f.s["samples"], csv.shape[1])
    np.testing.assert_allclose(table, csv, rtol=1e-8, atol=1e-12)      # %.9g of the CSV
    write_csv(tmp_path / "again.csv", table)
    assert (tmp_path / "again.csv").read_bytes() == (f.run / "flight.csv").read_bytes()


def test_plot_draws_the_figures_from_the_mcap(flight, tmp_path):
    f = flight
    p = subprocess.run([sys.executable, "-m", "quad_bringup.plots", str(f.run / "flight.mcap"),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=300, check=False)
    assert p.returncode == 0, p.stderr
    for fig in ("fig4_path3d", "fig5a_position", "fig5b_attitude", "fig6a_velocity",
                "fig6b_inputs", "fig7a_position_error", "fig7b_attitude_error"):
        assert (tmp_path / f"{fig}.png").stat().st_size > 10_000
    bad = subprocess.run([sys.executable, "-m", "quad_bringup.plots", str(tmp_path / "none.mcap")],
                         capture_output=True, text=True, timeout=60, check=False)
    assert bad.returncode == 2 and "neither" in bad.stderr


def finite(*values):
    return all(math.isfinite(v) for v in values)


def test_path_and_markers_are_well_formed(flight):
    f = flight
    paths = [(lt, d) for t, lt, _, d in f.msgs if t == "/path"]
    markers = [(lt, d) for t, lt, _, d in f.msgs if t == "/markers"]
    n = round(DURATION / 0.1) + 1                      # viz_period 0.1 s from t = 0
    assert len(paths) == len(markers) == n
    assert [lt for lt, _ in paths] == [k * 100_000_000 for k in range(n)]
    for k, (lt, p) in enumerate(paths):
        assert p.header.frame_id == "world"
        assert len(p.poses) == min(k + 1, PATH_LENGTH)     # bounded: the last poses
        stamps = [ps.header.stamp.sec * 10**9 + ps.header.stamp.nanosec for ps in p.poses]
        assert stamps == [lt - 100_000_000 * i for i in range(len(stamps))][::-1]
        for ps in p.poses:
            q, x = ps.pose.orientation, ps.pose.position
            assert ps.header.frame_id == "world" and finite(x.x, x.y, x.z)
            assert abs(math.sqrt(q.w ** 2 + q.x ** 2 + q.y ** 2 + q.z ** 2) - 1.0) < 1e-9
    assert paths[0][1].poses[0].pose.position.z == -1.0          # the study's start
    arm = 0.225
    for lt, m in markers:
        kinds = [mk.type for mk in m.markers]
        assert kinds[:5] == [5, 3, 3, 3, 3] and kinds[5:] in ([], [2])   # LINE_LIST, CYLINDER
        body = m.markers[0]
        assert len(body.points) == 8
        centre = np.array([body.pose.position.x, body.pose.position.y, body.pose.position.z])
        for mk in m.markers:
            pos = (mk.pose.position.x, mk.pose.position.y, mk.pose.position.z)
            o = mk.pose.orientation
            assert mk.header.frame_id == "world" and finite(*pos, o.w, o.x, o.y, o.z)
            assert mk.header.stamp.sec * 10**9 + mk.header.stamp.nanosec == lt
            assert min(mk.scale.x, mk.scale.y, mk.scale.z) > 0.0 or mk.type == 5
        for rotor in m.markers[1:5]:
            d = np.array([rotor.pose.position.x, rotor.pose.position.y,
                          rotor.pose.position.z]) - centre
            assert abs(np.linalg.norm(d) - arm) < 1e-9
    assert any(len(m.markers) == 6 for _, m in markers)          # the reference point


def lockstep_records(msgs, ns=""):
    """(topic without the namespace, log time) -> bytes (a namespaced plant's clock is
    <ns>/clock: graph.node_args remaps it)."""
    out = {}
    for t, lt, raw, _ in msgs:
        t = t[len(ns):] if ns and t.startswith(ns + "/") else t
        if t in LOCKSTEP:
            out[(t, lt)] = raw
    return out


def test_recording_is_deterministic_and_namespaced(flight, tmp_path):
    """The same configuration in /quad1, viz off: the lockstep records (topic, log time,
    bytes) are those of the first flight, under the namespace."""
    f = flight
    p, run2, _ = fly(tmp_path, "ns", "--duration", str(DURATION), "--namespace", "/quad1",
                      "--set", "quad_sim.viz_period=0.0")
    assert p.returncode == 0, p.stderr
    _, summary2, msgs2 = read_all(run2 / "flight.mcap")
    topics2 = {c.topic for c in summary2.channels.values()}
    assert {"/quad1" + t for t in GRAPH_TOPICS - {"/diagnostics", "/rosout",
                                                  "/parameter_events"}} <= topics2
    assert "/clock" not in topics2 and "/state" not in topics2
    assert not any(t in ("/quad1/path", "/quad1/markers") for t, *_ in msgs2)  # viz off
    assert lockstep_records(msgs2, "/quad1") == lockstep_records(f.msgs)
    table2, _ = bag.read_table(run2 / "flight.mcap")
    assert (run2 / "flight.csv").read_bytes() == (f.run / "flight.csv").read_bytes()
    assert table2.shape == read_csv(run2 / "flight.csv").shape


def test_no_record_no_mcap(tmp_path):
    p, run, s = fly(tmp_path, "norec", "--duration", "0.5", "--no-record", "--no-plots")
    assert p.returncode == 0, p.stderr
    assert not (run / "flight.mcap").exists() and "mcap" not in s


def test_viz_parameters_are_declared_and_validated(graph):
    plant = graph.start("quad_sim", "plant", {"autostart": "false"})
    res = graph.call(DescribeParameters, "/plant/describe_parameters",
                     DescribeParameters.Request(names=["viz_period", "path_length"]))
    period, length = res.descriptors
    assert period.description and period.floating_point_range[0].from_value == 0.0
    assert length.integer_range[0].from_value == 1
    req = SetParameters.Request(parameters=[double_param("viz_period", 0.001)])
    r = graph.call(SetParameters, "/plant/set_parameters", req).results[0]
    assert not r.successful and "control_period" in r.reason
    for ok in (0.0, 0.25):
        req = SetParameters.Request(parameters=[double_param("viz_period", ok)])
        assert graph.call(SetParameters, "/plant/set_parameters", req).results[0].successful
    assert wait_for(lambda: graph.node.count_publishers("/markers"), 10, "markers publisher")
    codes = graph.stop()
    assert codes == {plant.name: 0}


def test_path_buffer_packs_the_cdr_rclpy_reads():
    """The plant publishes the path pre-packed (quad_core.messages.PathBuffer): the bytes
    must be the Path rclpy deserialises, for the frame it uses and others."""
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message

    from quad_core import messages as M
    for frame, packed in (("world", True), ("map", False), ("odom_frame_2", True)):
        buf = M.PathBuffer(4, frame)
        for k in range(7):
            buf.append((0.1 * k, -2.5, 1e-3 * k), (0.5, -0.5, 0.5, 0.5),
                       M.ns_to_stamp(k * 100_000_000 + 3))
        stamp = M.ns_to_stamp(9_876_543_210)
        out = buf.serialized(stamp)
        assert len(buf) == 4 and buf.fast is packed and isinstance(out, bytes) is packed
        msg = deserialize_message(out, Path) if packed else out
        assert msg == buf.message(stamp) and msg.header.frame_id == frame
        assert [p.pose.position.x for p in msg.poses] == [0.1 * k for k in range(3, 7)]
        if packed:
            assert out == buf.serialized(stamp)          # zeroed padding: deterministic


class FakeNode:
    """Just what GraphRecorder asks a node for."""

    def __init__(self, topics, qos):
        self.topics, self.qos, self.warnings, self.subscribed = topics, qos, [], {}
        self.callbacks, self.published = {}, []

    def count_publishers(self, topic):
        return 1

    def create_timer(self, period, cb):
        return SimpleNamespace(cancel=lambda: None)

    def create_publisher(self, msg_type, topic, qos):
        return SimpleNamespace(publish=lambda msg: self.published.append((topic, msg.data)),
                               topic_name=topic)

    def get_topic_names_and_types(self):
        return list(self.topics.items())

    def get_publishers_info_by_topic(self, topic):
        return [SimpleNamespace(qos_profile=self.qos, topic_type_hash="")]

    def get_logger(self):
        return SimpleNamespace(warning=self.warnings.append)

    def create_subscription(self, msg_type, topic, cb, qos, raw=False, event_callbacks=None):
        self.subscribed[topic] = (msg_type, qos, raw)
        self.callbacks[topic] = cb
        return SimpleNamespace(get_publisher_count=lambda: 1, topic_name=topic)


def test_topic_type_failures_are_logged_not_fatal(tmp_path):
    from quad_core.qos import QOS_LATCHED
    from quad_bringup.recorder import GraphRecorder
    node = FakeNode({"/odd": ["no_such_msgs/msg/Thing"], "/two": ["std_msgs/msg/String",
                                                                  "std_msgs/msg/Int32"],
                     "/chatter": ["std_msgs/msg/String"]}, QOS_LATCHED)
    rec = GraphRecorder(node, tmp_path / "f.mcap")
    rec.bag.defs = bag.Definitions([str(tmp_path)])      # no .msg files to be found
    node.topics["/late"] = ["std_msgs/msg/Int32"]
    rec.discover()
    assert set(rec.skipped) == {"/odd", "/two"} and set(node.subscribed) == {"/chatter", "/late"}
    assert "/late" in rec.bag.problems[0]                # recorded without a definition
    assert len(node.warnings) == 3
    _, qos, raw = node.subscribed["/chatter"]
    assert raw and qos.durability == QOS_LATCHED.durability      # latched: asked latched
    info = rec.close()
    assert set(info["mcap_skipped_topics"]) == {"/odd", "/two"}
    _, summary, _ = read_all(tmp_path / "f.mcap")
    schemas = {c.topic: summary.schemas.get(c.schema_id) for c in summary.channels.values()}
    assert schemas["/chatter"].data and schemas["/late"].data == b""


def test_the_mcap_recorder_keeps_every_step_and_asks_for_the_holes(tmp_path):
    """GraphRecorder fed serialized messages directly (no DDS): the episode's start from
    episode_time, every step held per topic (StepKeeper), a hole asked for on
    record_replay, the replay filling it, a replay of a step held already left out."""
    from quad_core import wire as W
    from quad_core.qos import QOS_LOCKSTEP
    from quad_core.types import VehicleState
    from quad_bringup.recorder import GraphRecorder
    step, t0 = 10_000_000, 50_000_000
    node = FakeNode({"/state": ["nav_msgs/msg/Odometry"],
                     "/episode_time": ["sensor_msgs/msg/TimeReference"]}, QOS_LOCKSTEP)
    rec = GraphRecorder(node, tmp_path / "f.mcap", period_ns=step)
    state, ep = node.callbacks["/state"], node.callbacks["/episode_time"]
    replay = node.callbacks["/replay/state"]
    for k in (0, 1, 3, 4):
        state(W.encode_state(t0 + k * step, VehicleState()))
    assert rec.keeper.settled_ns() == -1                    # the start is not known yet
    ep(W.encode_time_reference(t0, t0, "plant"))
    assert rec.keeper.settled_ns() == t0                    # /episode_time: t0 alone
    assert rec.keeper.contig["/state"] == t0 + step         # /state: a hole at step 2
    assert not rec.keeper.complete(t0 + 4 * step)
    rec.keeper.repair(1.0, rec.ask, rec.may_ask)
    assert ("record_replay", f"/state {t0 + 2 * step} {t0 + 4 * step}") in node.published
    assert ("record_replay", f"/episode_time {t0 + step} {t0 + 4 * step}") in node.published
    replay(W.encode_state(t0 + 2 * step, VehicleState()))
    replay(W.encode_state(t0 + 3 * step, VehicleState()))   # held already: not recorded
    for k in range(1, 5):
        ep(W.encode_time_reference(t0 + k * step, t0, "plant"))
    assert rec.keeper.complete(t0 + 4 * step)
    assert rec.stamp_counts() == {"/state": 5, "/episode_time": 5}
    info = rec.close()
    assert info["mcap_replayed_messages"] == 1 and info["mcap_replay_requests"] == 2


@pytest.mark.parametrize("layout", [(), ("--compose",)], ids=["separate", "composed"])
def test_ctrl_c_mid_flight_leaves_every_step_it_flew_recorded(tmp_path, layout):
    """Ctrl-C (SIGINT) to fly in the middle of a long flight, two CPU hogs beside it: fly
    says the flight was aborted (exit 1), and the run folder holds every step the plant
    took, in flight.csv and flight.mcap alike. The recorder stops acknowledging, the plant
    stops within its record window, and the steps it ran ahead are recorded while the
    nodes are still there to repair them; only then do the nodes stop."""
    from quad_bringup.graph import pick_domain_id, release_domain_id
    domain = pick_domain_id()
    csv = tmp_path / "stopped" / "flight.csv"
    try:
        with cpu_hogs(2):
            p = launch(tmp_path, "stopped", domain, "--duration", "600", "--quiet", *layout)
            wait_for(lambda: p.poll() is not None
                     or (csv.exists() and csv.read_text().count("\n") > 300), 240,
                     "the flight to be 3 s in")
            p.send_signal(signal.SIGINT)
            _, err = p.communicate(timeout=120)
    finally:
        release_domain_id(domain)
    s = summary(tmp_path, "stopped")
    assert p.returncode == 1 and s["exit_status"] == "aborted", err[-3000:]
    rec = s["record"]
    assert rec["complete"] and "cut_off_step" not in rec, rec
    assert 300 <= s["steps"] < 60_000
    assert rec["rows"] == s["steps"] + 1 == len(read_csv(csv))
    # Every step 0..steps of every lockstep topic; the reference and its tick for the
    # next one too, announced ahead of the step the plant was held before.
    held = {t: n for t, n in rec["mcap_stamps"].items() if t in LOCKSTEP}
    assert set(held) == set(LOCKSTEP)
    assert all(n - (s["steps"] + 1) in (0, 1) for n in held.values()), (s["steps"], held)

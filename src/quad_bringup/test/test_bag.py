"""quad_bringup.bag: ros2msg definitions as rosbag2 builds them, the MCAP writer's log times,
order and metadata, and the flight table rebuilt from a recording.

CDR test messages are encoded by mcap_ros2 (an encoder independent of the code under test)
from the definitions quad_bringup.bag builds."""
import io
import math

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from quad_bringup import bag
from quad_bringup.metrics import IDX

DEFS = bag.Definitions()
SEP = "=" * 80


def headers(text):
    """The ``MSG:`` names of a full definition, in order."""
    lines = text.split("\n")
    out = []
    for i, line in enumerate(lines):
        if line.startswith("MSG: "):
            assert lines[i - 1] == SEP, (i, lines[i - 1])
            out.append(line[5:])
    assert text.count(SEP) == len(out)
    return out


def encode(type_name, messages):
    """CDR bytes of ``messages`` (dicts) encoded by mcap_ros2 from our definition."""
    buf = io.BytesIO()
    w = Ros2Writer(buf)
    schema = w.register_msgdef(type_name, DEFS.full_text(type_name))
    for m in messages:
        w.write_message("/x", schema, m, log_time=0)
    w.finish()
    buf.seek(0)
    return [m.data for _, _, m in make_reader(buf).iter_messages()]


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def test_odometry_definition_is_rosbag2s_concatenation():
    text = DEFS.full_text("nav_msgs/msg/Odometry")
    assert text.startswith(DEFS.msg_text("nav_msgs/msg/Odometry"))
    # Dependencies sorted, depth first, each once: what rosbag2 writes for Odometry.
    assert headers(text) == [
        "geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose", "geometry_msgs/Point",
        "geometry_msgs/Quaternion", "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist",
        "geometry_msgs/Vector3", "std_msgs/Header", "builtin_interfaces/Time"]
    for name in headers(text):
        assert f"\n{SEP}\nMSG: {name}\n{DEFS.msg_text(name)}" in text


def test_unqualified_field_types_resolve_in_their_own_package():
    text = DEFS.full_text("visualization_msgs/msg/MarkerArray")
    h = headers(text)
    assert h[0] == "visualization_msgs/Marker"
    assert {"visualization_msgs/UVCoordinate", "visualization_msgs/MeshFile",
            "std_msgs/ColorRGBA", "builtin_interfaces/Duration"} <= set(h)
    assert headers(DEFS.full_text("diagnostic_msgs/msg/DiagnosticArray"))[0] == \
        "diagnostic_msgs/DiagnosticStatus"


INTS = {"int8": 7, "uint8": 200, "int16": -300, "uint16": 60000, "int32": -70000,
        "uint32": 4_000_000_000, "int64": -2**40, "uint64": 2**50}


def filled(msg_class, depth=0):
    """An rclpy message with a distinct non-default value in every field (two elements in
    every sequence), so a field out of place or of the wrong size shows."""
    import importlib
    msg = msg_class()
    for name, kind in msg.get_fields_and_field_types().items():
        value = _value(kind, depth, importlib)
        if value is not None:
            setattr(msg, name, value)
    return msg


def _value(kind, depth, importlib):
    base, _, size = kind.partition("[")
    if base.startswith("sequence<"):
        inner = base[len("sequence<"):].split(",")[0].rstrip(">")
        return [v for v in (_value(inner, depth + 1, importlib) for _ in range(2))
                if v is not None] if depth < 4 else []
    if size:
        n = int(size.rstrip("]")) if size.rstrip("]") else 2
        return [_value(base, depth + 1, importlib)] * n
    if base in ("double", "float"):
        return float(np.float32(1.25 + depth))
    if base in INTS:
        return INTS[base]
    if base == "boolean":
        return True
    if base.startswith("string"):
        return f"s{depth}"
    if "/" in base:
        pkg, name = base.split("/")
        return filled(getattr(importlib.import_module(f"{pkg}.msg"), name), depth + 1)
    return None           # octet, char: left at their default


def same(a, b, where=""):
    if hasattr(a, "get_fields_and_field_types"):
        for name in a.get_fields_and_field_types():
            same(getattr(a, name), getattr(b, name), f"{where}.{name}")
    elif isinstance(a, (list, tuple, np.ndarray)) or type(a).__name__ == "array":
        a, b = list(a), list(b)
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{where}[{i}]")
    else:
        if isinstance(a, bytes) and len(a) == 1:      # an rclpy byte field; mcap_ros2's int
            a = a[0]
        assert a == b, (where, a, b)


@pytest.mark.parametrize("type_name", [
    "nav_msgs/msg/Odometry", "nav_msgs/msg/Path", "rosgraph_msgs/msg/Clock",
    "sensor_msgs/msg/JointState", "sensor_msgs/msg/TimeReference",
    "trajectory_msgs/msg/MultiDOFJointTrajectory", "geometry_msgs/msg/QuaternionStamped",
    "geometry_msgs/msg/WrenchStamped", "diagnostic_msgs/msg/DiagnosticStatus",
    "diagnostic_msgs/msg/DiagnosticArray", "visualization_msgs/msg/MarkerArray",
    "rcl_interfaces/msg/Log", "rcl_interfaces/msg/ParameterEvent"])
def test_every_definition_of_the_graph_reads_what_rclpy_writes(type_name):
    """The definition written into the MCAP, given to an independent decoder (mcap_ros2),
    reads rclpy's serialization of a message with every field set back to that message."""
    import importlib
    from rclpy.serialization import serialize_message
    pkg, _, name = type_name.split("/")
    msg = filled(getattr(importlib.import_module(f"{pkg}.msg"), name))
    decoded = DecoderFactory().decoder_for("cdr", make_schema(type_name))(
        serialize_message(msg))
    same(msg, decoded)


def make_schema(type_name):
    from mcap.records import Schema
    return Schema(id=1, name=type_name, encoding="ros2msg",
                  data=DEFS.full_text(type_name).encode())


def test_missing_definition_is_a_lookup_error_naming_where_it_looked(tmp_path):
    d = bag.Definitions([str(tmp_path)])
    with pytest.raises(LookupError, match=str(tmp_path)):
        d.full_text("nav_msgs/msg/Odometry")
    with pytest.raises(ValueError):
        bag.split_type("not a type")


def test_stamp_offsets_and_reading_stamps():
    assert DEFS.stamp_offset("nav_msgs/msg/Odometry") == (0, False)
    assert DEFS.stamp_offset("rosgraph_msgs/msg/Clock") == (0, False)
    assert DEFS.stamp_offset("visualization_msgs/msg/MarkerArray") == (4, True)
    assert DEFS.stamp_offset("diagnostic_msgs/msg/DiagnosticStatus") is None
    ns = 12_345_678_901
    odom = encode("nav_msgs/msg/Odometry", [{"header": {"stamp": stamp(ns)}}])[0]
    assert bag.read_stamp(odom, (0, False)) == ns
    big = bytes([0, 0, 0, 0]) + (12).to_bytes(4, "big") + (345_678_901).to_bytes(4, "big")
    assert bag.read_stamp(big, (0, False)) == ns
    markers = encode("visualization_msgs/msg/MarkerArray",
                     [{"markers": [{"header": {"stamp": stamp(ns)}}]}, {"markers": []}])
    assert bag.read_stamp(markers[0], (4, True)) == ns
    assert bag.read_stamp(markers[1], (4, True)) is None


def test_qos_yaml_is_rosbag2s():
    p = {"history": "keep_last", "depth": 50, "reliability": "reliable",
         "durability": "transient_local", "liveliness": "automatic", "deadline": 0,
         "lifespan": 1_500_000_000, "liveliness_lease_duration": 0,
         "avoid_ros_namespace_conventions": False}
    assert bag.qos_yaml([p]) == (
        "- history: keep_last\n  depth: 50\n  reliability: reliable\n"
        "  durability: transient_local\n  deadline:\n    sec: 0\n    nsec: 0\n"
        "  lifespan:\n    sec: 1\n    nsec: 500000000\n  liveliness: automatic\n"
        "  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
        "  avoid_ros_namespace_conventions: false")
    import yaml
    assert len(yaml.safe_load(bag.qos_yaml([p, p]))) == 2


def test_topic_names_resolve_in_the_namespace():
    assert bag.resolve("state") == "/state"
    assert bag.resolve("state", "/quad1") == "/quad1/state"
    assert bag.resolve("state", "quad1/") == "/quad1/state"
    assert bag.resolve("/clock", "/quad1") == "/clock"


def open_summary(path):
    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        return r.get_header(), r.get_summary(), [
            (ch.topic, m.log_time, m.publish_time, m.sequence, d)
            for _, ch, m, d in r.iter_decoded_messages(log_time_order=False)]


def test_writer_log_times_order_and_metadata(tmp_path):
    path = tmp_path / "t.mcap"
    w = bag.BagWriter(path, namespace="/q", window_ns=50_000_000)
    assert w.add_topic("/q/state", "nav_msgs/msg/Odometry", qos="- history: keep_last") == ""
    w.add_topic("/q/clock", "rosgraph_msgs/msg/Clock")
    w.add_topic("/q/status", "diagnostic_msgs/msg/DiagnosticStatus")
    w.add_topic("/q/markers", "visualization_msgs/msg/MarkerArray")
    why = bag.BagWriter.add_topic(w, "/q/odd", "no_such_msgs/msg/Thing")
    assert "no_such_msgs" in why and w.problems == [why]
    def odom(ns):
        return encode("nav_msgs/msg/Odometry",
                      [{"header": {"stamp": stamp(ns), "frame_id": "world"}}])[0]

    def clock(ns):
        return encode("rosgraph_msgs/msg/Clock", [{"clock": stamp(ns)}])[0]
    status = encode("diagnostic_msgs/msg/DiagnosticStatus",
                    [{"message": "running", "values": []}])[0]
    empty_markers = encode("visualization_msgs/msg/MarkerArray", [{"markers": []}])[0]
    ms = 1_000_000
    # Arrival order differs from stamp order across topics: the state of a step first.
    assert w.write("/q/status", status) == 0          # before any simulated time
    assert w.write("/q/state", odom(10 * ms)) == 10 * ms
    assert w.write("/q/clock", clock(10 * ms)) == 10 * ms
    assert w.write("/q/clock", clock(20 * ms)) == 20 * ms
    assert w.write("/q/state", odom(20 * ms)) == 20 * ms
    assert w.write("/q/status", status) == 20 * ms    # latest simulated time
    assert w.write("/q/markers", empty_markers) == 20 * ms   # no stamp to read
    assert w.write("/q/clock", clock(200 * ms)) == 200 * ms
    assert w.write("/q/state", odom(15 * ms)) == 15 * ms     # late: after the window closed
    assert w.has("/q/state", 20 * ms) and not w.has("/q/state", 30 * ms)
    info = w.close()
    assert info["mcap_messages"] == 9 and info["mcap_late_messages"] == 1
    assert w.counts()["/q/state"] == 3
    header, summary, msgs = open_summary(path)
    assert header.profile == "ros2"
    chans = {c.topic: c for c in summary.channels.values()}
    assert set(chans) == {"/q/state", "/q/clock", "/q/status", "/q/markers", "/q/odd"}
    assert all(c.message_encoding == "cdr" for c in chans.values())
    assert chans["/q/state"].metadata == {"offered_qos_profiles": "- history: keep_last"}
    s = summary.schemas[chans["/q/state"].schema_id]
    assert (s.name, s.encoding) == ("nav_msgs/msg/Odometry", "ros2msg")
    assert s.data.decode() == DEFS.full_text("nav_msgs/msg/Odometry")
    # In (log time, topic) order through the window; the late one where it came.
    assert [(t, lt) for t, lt, _, _, _ in msgs] == [
        ("/q/status", 0), ("/q/clock", 10 * ms), ("/q/state", 10 * ms), ("/q/clock", 20 * ms),
        ("/q/markers", 20 * ms), ("/q/state", 20 * ms), ("/q/status", 20 * ms),
        ("/q/state", 15 * ms), ("/q/clock", 200 * ms)]
    assert all(pt == lt for _, lt, pt, _, _ in msgs)
    assert [seq for t, _, _, seq, _ in msgs if t == "/q/state"] == [1, 2, 3]
    assert msgs[2][4].header.frame_id == "world"
    st = summary.statistics
    assert (st.message_start_time, st.message_end_time) == (0, 200 * ms)


def flight_messages(steps=3, period_ns=10_000_000, start_ns=500_000_000):
    """(topic, type, message dict) of a tiny lockstep flight, as the stack publishes it."""
    out = [("/q/episode_time", "sensor_msgs/msg/TimeReference",
            {"header": {"stamp": stamp(start_ns)}, "time_ref": stamp(start_ns)})]
    for k in range(steps + 1):
        ns = start_ns + k * period_ns
        h = {"stamp": stamp(ns), "frame_id": "world"}
        hb = {"stamp": stamp(ns), "frame_id": "base_link"}      # the body-frame topics
        c, s = math.cos(0.05 * k), math.sin(0.05 * k)      # yaw 0.1 k
        out += [
            ("/q/state", "nav_msgs/msg/Odometry", {
                "header": h, "pose": {"pose": {"position": {"x": 0.1 * k, "y": -0.2, "z": 1.0},
                                               "orientation": {"w": c, "z": s}}},
                "twist": {"twist": {"linear": {"x": 1.0}, "angular": {"z": 0.5}}}}),
            ("/q/reference", "trajectory_msgs/msg/MultiDOFJointTrajectory", {
                "header": h, "points": [{"transforms": [{"translation": {"x": 2.0, "z": 2.0},
                                                         "rotation": {"w": 1.0}}],
                                         "velocities": [{"linear": {"y": 0.6}}],
                                         "accelerations": [{}]}]}),
            ("/q/attitude_setpoint", "geometry_msgs/msg/QuaternionStamped",
             {"header": h, "quaternion": {"w": 1.0}}),
            ("/q/thrust", "geometry_msgs/msg/WrenchStamped",
             {"header": hb, "wrench": {"force": {"z": 17.0 + k}}}),
            ("/q/torque", "geometry_msgs/msg/WrenchStamped",
             {"header": hb, "wrench": {"torque": {"x": 0.1, "y": 0.2, "z": 0.3}}}),
            ("/q/rotor_speeds", "sensor_msgs/msg/JointState",
             {"header": hb, "velocity": [340.0 + k, 341.0, 342.0, 343.0]})]
    out.append(("/q/status", "diagnostic_msgs/msg/DiagnosticStatus",
                {"message": "finished", "values": [{"key": "outcome", "value": "finished"}]}))
    return out


def test_flight_table_from_a_recording(tmp_path):
    path = tmp_path / "flight.mcap"
    w = bag.BagWriter(path, namespace="/q")
    for topic, type_name, msg in flight_messages():
        if topic not in w.channels:
            w.add_topic(topic, type_name)
        w.write(topic, encode(type_name, [msg])[0])
    w.close()
    table, ft = bag.read_table(path)
    assert ft.status == {"outcome": "finished", "message": "finished"}
    assert table.shape == (4, len(IDX))
    def c(name):
        return table[:, IDX[name]]
    np.testing.assert_allclose(c("t"), [0.0, 0.01, 0.02, 0.03])
    np.testing.assert_allclose(c("x"), [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(c("yaw"), [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    # Body velocity (1, 0, 0) turned into the world frame by the yaw.
    np.testing.assert_allclose(c("vx"), np.cos(c("yaw")), atol=1e-12)
    np.testing.assert_allclose(c("vy"), np.sin(c("yaw")), atol=1e-12)
    np.testing.assert_allclose(c("r"), 0.5)
    assert np.all(c("x_ref") == 2.0) and np.all(c("vy_ref") == 0.6)
    np.testing.assert_allclose(c("u1"), [17.0, 18.0, 19.0, 20.0])
    np.testing.assert_allclose(table[:, IDX["u2"]:IDX["u4"] + 1], [[0.1, 0.2, 0.3]] * 4)
    np.testing.assert_allclose(c("omega1"), [340.0, 341.0, 342.0, 343.0])
    assert np.all(c("roll_sp") == 0.0)
    with pytest.raises(ValueError, match="several graphs"):
        w2 = bag.BagWriter(tmp_path / "two.mcap")
        for topic in ("/a/state", "/b/state"):
            w2.add_topic(topic, "nav_msgs/msg/Odometry")
        w2.close()
        bag.read_table(tmp_path / "two.mcap")


def test_the_estimate_against_the_truth_with_its_nees(tmp_path):
    """read_estimation: err, sigma and NEES of state (with its covariances) against
    ground_truth, by stamp. The estimate is off by (10, 20, 0) mm, 20 mrad of yaw and, in
    its own body frame, 0.1 m/s forward; the covariances make each NEES known."""
    def odom(ns, pos, yaw, vx, pose_diag, twist_diag):
        c, s = math.cos(yaw / 2), math.sin(yaw / 2)
        diag = lambda d: [d[i] if i == j else 0.0 for i in range(6) for j in range(6)]  # noqa: E731
        return {"header": {"stamp": stamp(ns), "frame_id": "world"},
                "child_frame_id": "base_link",
                "pose": {"pose": {"position": dict(zip("xyz", pos)),
                                  "orientation": {"w": c, "z": s}},
                         "covariance": diag(pose_diag)},
                "twist": {"twist": {"linear": {"x": vx}}, "covariance": diag(twist_diag)}}
    path = tmp_path / "flight.mcap"
    w = bag.BagWriter(path)
    T = "nav_msgs/msg/Odometry"
    for t in ("/state", "/ground_truth"):
        w.add_topic(t, T)
    for k in range(3):
        ns = 10_000_000 * k
        w.write("/ground_truth", encode(T, [odom(ns, (0.0, 0.0, 1.0), 0.0, 0.0, [1.0] * 6,
                                                 [1.0] * 6)])[0])
        w.write("/state", encode(T, [odom(ns, (0.01, 0.02, 1.0), 0.02, 0.1,
                                          [1e-4, 4e-4, 1.0, 1e-4, 1e-4, 4e-4],
                                          [0.01, 0.04, 0.04, 1.0, 1.0, 1.0])])[0])
    w.close()
    est = bag.read_estimation(path)
    assert est["t"].tolist() == pytest.approx([0.0, 0.01, 0.02])
    assert est["err"][0].tolist() == pytest.approx([0.01, 0.02, 0.0, 0.0, 0.0, 0.02])
    assert est["sigma"][0].tolist() == pytest.approx([0.01, 0.02, 1.0, 0.01, 0.01, 0.02])
    # position 1 + 1; velocity (the twist's body frame turned by the estimate's yaw) 1;
    # attitude 1.
    assert est["nees"].tolist() == [pytest.approx([2.0, 1.0, 1.0])] * 3

"""Reading what a killed launcher, a full disk or a hostile user leaves, without ROS: a
flight.csv whose last line is cut, an MCAP recording cut anywhere, summaries that are not
run summaries. (test/integration/test_recover_run.py runs recover and plot on real run
folders.)"""
from __future__ import annotations

import json
import math
import os
import struct

import numpy as np
import pytest

from quad_bringup import bag
from quad_bringup.metrics import COLUMNS, CSV_HEADER, csv_text, parse_csv, read_csv_cut
from quad_bringup.recover import BadRun, examine, read_summary, recover_mcap
from quad_core import wire as W
from quad_core.types import Reference, VehicleState

STEPS = 300


def _table(n=5):
    rng = np.random.default_rng(1)
    t = rng.normal(size=(n, len(COLUMNS)))
    t[:, 0] = np.arange(n) * 0.01
    t[1, 3] = math.nan
    return t


# -- flight.csv --------------------------------------------------------------------------
def test_csv_text_is_what_the_recorder_writes():
    t = _table()
    import io
    buf = io.StringIO()
    np.savetxt(buf, t, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.9g")
    assert csv_text(t) == buf.getvalue()
    back, cut = parse_csv(csv_text(t))
    assert cut == "" and np.allclose(back, t, rtol=1e-8, equal_nan=True)


@pytest.mark.parametrize("keep", [1, 10, 100, -1])
def test_a_csv_cut_inside_its_last_line_keeps_every_complete_row(keep):
    text = csv_text(_table(5))
    whole = len(text.split("\n")[-2])              # the last row's length
    cut_text = text[: len(text) - 1 - whole + (keep if keep > 0 else whole)]
    table, cut = parse_csv(cut_text)
    assert len(table) == 4 and cut and not cut.endswith("\n")


@pytest.mark.parametrize("n", [0, 1, 5, len(CSV_HEADER)])
def test_a_csv_cut_inside_its_header_has_no_rows(n):
    table, cut = parse_csv(CSV_HEADER[:n])
    assert table.shape == (0, len(COLUMNS)) and cut == CSV_HEADER[:n]


@pytest.mark.parametrize("text,where", [
    ("t,x\n1,2\n", "header"),
    ("abc\n", "header"),
    (CSV_HEADER + "\n1,2,3\n", "line 2"),
    (CSV_HEADER + "\n" + ",".join(["0"] * 31) + "\n" + ",".join(["x"] * 31) + "\n",
     "line 3"),
])
def test_a_csv_that_is_not_a_flight_table_is_refused_saying_where(text, where):
    with pytest.raises(ValueError, match=where):
        parse_csv(text)


def test_a_csv_that_is_a_folder_or_binary_is_refused(tmp_path):
    (tmp_path / "d.csv").mkdir()
    (tmp_path / "b.csv").write_bytes(b"\xff\xfe\x00garbage")
    for name in ("d.csv", "b.csv"):
        with pytest.raises(ValueError):
            read_csv_cut(tmp_path / name)


# -- summary.json --------------------------------------------------------------------------
@pytest.mark.parametrize("text,why", [
    ("[1, 2]", "JSON list"), ('"running"', "JSON str"), ("{\"exit", "not valid JSON"),
    ("{}" * 1, None), ("\xff", "not valid JSON"), ("[" * 100000, "nested too deep|JSON"),
    ('{"exit_status": "running", "launcher_pid": 1e20}', "launcher_pid"),
    ('{"exit_status": "running", "launcher_pid": -5}', "launcher_pid"),
    ('{"exit_status": "running", "launcher_pid": "abc"}', "launcher_pid"),
    ('{"exit_status": "running", "launcher_pid": 100000000000000000000}', "launcher_pid"),
    ('{"exit_status": "running", "launcher_pid": true}', "launcher_pid"),
    ('{"exit_status": 3}', "exit_status"),
])
def test_a_summary_that_is_not_a_run_summary_is_refused_in_one_line(tmp_path, text, why):
    (tmp_path / "summary.json").write_text(text)
    if why is None:
        assert read_summary(tmp_path) == {}
        return
    with pytest.raises(BadRun, match=why) as e:
        read_summary(tmp_path)
    assert "\n" not in str(e.value)


def test_null_stands_where_a_number_was_nan(tmp_path):
    s = {"exit_status": "finished", "max_abs_err_roll_after_transient": None,
         "rms_err_x": None, "steps": 3}
    (tmp_path / "summary.json").write_text(json.dumps(s))
    assert read_summary(tmp_path) == s


def test_a_folder_that_is_no_run_folder_is_refused(tmp_path):
    with pytest.raises(BadRun, match="not a run folder"):
        examine(tmp_path)
    with pytest.raises(BadRun, match="does not exist"):
        examine(tmp_path / "nosuch")


# -- recordings cut anywhere -------------------------------------------------------------
def _write_flight(path, steps=STEPS, **kw):
    w = bag.BagWriter(path, chunk_size=4096, **kw)
    for topic, typ in (("/state", "nav_msgs/msg/Odometry"),
                       ("/reference", "trajectory_msgs/msg/MultiDOFJointTrajectory"),
                       ("/episode_time", "sensor_msgs/msg/TimeReference")):
        assert w.add_topic(topic, typ) == ""
    w.write("/episode_time", W.encode_time_reference(0, 0, "episode 1"))
    for k in range(steps):
        ns = k * 10_000_000
        w.write("/state", W.encode_state(ns, VehicleState(ns * 1e-9, (0.001 * k, 0.0, 1.0))))
        w.write("/reference", W.encode_reference(ns // 10**9, ns % 10**9,
                                                 Reference(ns * 1e-9, (0.0, 0.0, 1.0))))
    w.close()


def top_level_records(data: bytes) -> list:
    """(opcode, start, end) of each record outside the chunks, after the magic."""
    out, pos = [], len(bag.MAGIC)
    while pos + 9 <= len(data) - len(bag.MAGIC):
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((op, pos, pos + 9 + length))
        pos += 9 + length
    return out


def cut_offsets(data: bytes) -> list:
    """Offsets inside the magic, inside and at the edge of every top-level record (header,
    chunks, message indexes, data end, each summary record, the footer) and inside the
    closing magic."""
    offs = {1, 4, len(bag.MAGIC), len(data) - 1, len(data) - 5}
    by_kind: dict = {}
    for op, start, end in top_level_records(data):
        by_kind.setdefault(op, []).append((start, end))
    for records in by_kind.values():            # the first and the last of each kind
        for start, end in {records[0], records[-1]}:
            offs |= {start, start + 1, start + 9, (start + end) // 2, end - 1}
    return sorted(o for o in offs if 0 < o < len(data))


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "flight.mcap"
    _write_flight(path)
    table, _ = bag.read_table(path)
    assert len(table) == STEPS
    return path.read_bytes(), table


def test_cut_offsets_reach_every_part_of_the_file(recording):
    ops = {op for op, _, _ in top_level_records(recording[0])}
    # header, footer, schema, channel, chunk, message index, chunk index, statistics,
    # summary offset, data end
    assert {0x01, 0x02, 0x03, 0x04, 0x06, 0x07, 0x08, 0x0B, 0x0E, 0x0F} <= ops


def test_a_recording_cut_anywhere_reads_and_rebuilds_to_a_prefix_of_its_table(recording,
                                                                              tmp_path):
    data, full = recording
    data_end = next(s for op, s, _ in top_level_records(data) if op == 0x0F)
    offsets = cut_offsets(data)
    assert len(offsets) > 60
    for off in offsets:
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[:off])
        assert bag.recording_state(cut) is not None, off
        table, ft = bag.read_table(cut)
        assert ft.cut, off
        out = tmp_path / "out.mcap"
        info = recover_mcap(cut, out)
        assert bag.recording_state(out) is None, off
        again, _ = bag.read_table(out)
        assert np.array_equal(again, table, equal_nan=True), off
        assert np.array_equal(table, full[: len(table)], equal_nan=True), off
        if off >= data_end:                          # the data section is whole
            assert len(table) == STEPS and info["channels"] == 3, off
        assert info["channels"] <= 3, off             # each channel once, never twice
        os.unlink(out)


@pytest.mark.parametrize("content,why", [(b"", "empty"), (b"\x00" * 100, "MCAP magic"),
                                         (os.urandom(5000), "MCAP magic")])
def test_bytes_that_are_no_recording_are_refused(tmp_path, content, why):
    p = tmp_path / "x.mcap"
    p.write_bytes(content)
    with pytest.raises(bag.NotARecording, match=why):
        bag.read_table(p)
    (tmp_path / "d.mcap").mkdir()
    with pytest.raises(bag.NotARecording, match="folder"):
        bag.read_table(tmp_path / "d.mcap")


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_the_chunk_a_file_ends_inside_gives_the_records_it_begins_with(tmp_path, compression):
    path = tmp_path / "flight.mcap"
    _write_flight(path, compression=compression)
    full, _ = bag.read_table(path)
    data = path.read_bytes()
    chunks = [(s, e) for op, s, e in top_level_records(data) if op == 0x06]
    start, end = chunks[len(chunks) // 2]
    (tmp_path / "a.mcap").write_bytes(data[:start])              # the chunks before it
    (tmp_path / "b.mcap").write_bytes(data[:end - 1])            # and most of it
    before, _ = bag.read_table(tmp_path / "a.mcap")
    inside, ft = bag.read_table(tmp_path / "b.mcap")
    assert np.array_equal(inside, full[:len(inside)], equal_nan=True)
    if compression == "none":                                   # zstd: whole blocks only
        assert len(inside) > len(before) and "kept" in ft.cut

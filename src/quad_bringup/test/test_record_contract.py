"""The run folder's contract without ROS: the command line's checks, the record's
completeness check, recovery of a truncated MCAP, readers that survive bad records, the
flight table's first-wins filing and the real-time deadline figures."""
from __future__ import annotations

import datetime as real_dt
import math

import numpy as np
import pytest
from mcap.reader import make_reader

from quad_bringup import bag
from quad_core import wire as W
from quad_sim.deadlines import Deadlines
from quad_bringup.flight_table import FlightTable
from quad_bringup.verdict import check_record
from quad_bringup.runfolder import make_run_dir
from quad_bringup.metrics import COLUMNS
from quad_bringup.preflight import (PreflightError, check_domain_id, check_namespace, coerce,
                                read_params_file)
from quad_bringup.recover import mcap_readable, recover_mcap
from quad_core.params import Param
from quad_core.types import Reference, VehicleState


K1 = Param("k1", 15.0, "gain", 0.0, 1000.0)
N = Param("count", 3, "a count", 1, 10)
B = Param("flag", True, "a flag")
S = Param("mode", "lockstep", "a mode")
V = Param("position", [0.0, 0.0, -1.0], "m")


# -- preflight ---------------------------------------------------------------------------
def test_values_are_checked_against_the_declared_type_and_range():
    assert coerce(K1, 20, "") == 20.0 and isinstance(coerce(K1, 20, ""), float)
    assert coerce(N, 4, "") == 4 and coerce(B, False, "") is False
    assert coerce(S, "realtime", "") == "realtime"
    assert coerce(V, [1, 2, 3.5], "") == [1.0, 2.0, 3.5]
    for p, bad, why in [(K1, "abc", "expected double"), (K1, True, "expected double"),
                        (K1, -3.0, "outside its range [0, 1000]"),
                        (K1, math.nan, "not a finite number"), (N, 2.5, "expected integer"),
                        (N, 11, "outside its range"), (B, 1, "expected bool"),
                        (S, 3, "expected string"), (V, ["a"], "expected array"),
                        (V, 1.0, "expected array")]:
        with pytest.raises(PreflightError, match=why.replace("[", r"\[")):
            coerce(p, bad, "--set x.")


def test_a_params_file_needs_ros_parameters_under_a_node_key(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    k1: 2.0\nbackstepping:\n  ros__parameters:\n"
                 "    k2: 3.0\nmpc:\n  ros__parameters:\n    horizon: 5\n")
    assert read_params_file(f, "backstepping") == {"k1": 2.0, "k2": 3.0}
    for text, why in [("k1: 2.0\n", "has no 'ros__parameters'"),
                      ("/**:\n  k1: 2.0\n", "has no 'ros__parameters'"),
                      ("", "must map node names"), ("/**: [1, 2\n", "not valid YAML"),
                      ("/**:\n  ros__parameters: 3\n", "is not a mapping")]:
        f.write_text(text)
        with pytest.raises(PreflightError, match=why):
            read_params_file(f, "backstepping")
    with pytest.raises(PreflightError, match="does not exist"):
        read_params_file(tmp_path / "nope.yaml", "backstepping")


def test_namespaces_and_domain_ids_follow_ros_rules():
    for ok in ("", "/", "uav1", "/uav1", "fleet/uav_2", "/a/b/c"):
        check_namespace(ok)
    for bad in ("bad name", "1uav", "uav/", "a//b", "a-b", "a__b", "ä"):
        with pytest.raises(PreflightError, match="not a valid ROS 2 namespace"):
            check_namespace(bad)
    assert check_domain_id(0) == 0 and check_domain_id(232) == 232
    for bad in (-1, 233, 999):
        with pytest.raises(PreflightError, match="0..232"):
            check_domain_id(bad)


def test_run_folders_are_never_shared(tmp_path, monkeypatch):
    class Frozen(real_dt.datetime):
        @classmethod
        def now(cls, tz=None):
            return real_dt.datetime(2026, 1, 2, 3, 4, 5, 678)
    import quad_bringup.launcher as L
    monkeypatch.setattr(L.dt, "datetime", Frozen)
    dirs = [make_run_dir(str(tmp_path), None, "tuned") for _ in range(3)]
    assert [d.name for d in dirs] == ["20260102-030405-000678-tuned",
                                      "20260102-030405-000678-tuned-2",
                                      "20260102-030405-000678-tuned-3"]
    with pytest.raises(FileExistsError):
        make_run_dir(str(tmp_path), dirs[0].name, "tuned")


# -- the record's completeness -------------------------------------------------------------
def _table(steps, dt=0.01):
    t = np.arange(steps + 1) * dt
    out = np.ones((steps + 1, len(COLUMNS)))
    out[:, 0] = t
    return out


def test_check_record_names_every_kind_of_hole():
    full = _table(100)
    counts = {"/state": 101, "/thrust": 101}
    assert check_record(full, 100, 10_000_000, counts, True)["complete"]
    r = check_record(np.delete(full, [40, 41], axis=0), 100, 10_000_000, counts, True)
    assert not r["complete"] and "99 of 101 steps" in r["problem"] and "1 gaps" in r["problem"]
    assert r["missing_steps"] == 2
    nan = full.copy()
    nan[7, 23] = np.nan
    r = check_record(nan, 100, 10_000_000, counts, True)
    assert not r["complete"] and "1 rows with empty cells" in r["problem"]
    r = check_record(full, 100, 10_000_000, {"/state": 101, "/thrust": 97}, True)
    assert not r["complete"] and "/thrust (97 of 101)" in r["problem"]
    # A pose every 2 steps (frames with steps 0, 2, ..., 100): 51 are due.
    frames = {"/pose": 20_000_000}
    assert check_record(full, 100, 10_000_000, {**counts, "/pose": 51}, True,
                        frame_periods=frames)["complete"]
    r = check_record(full, 100, 10_000_000, {**counts, "/pose": 50}, True, frame_periods=frames)
    assert not r["complete"] and "/pose (50 of 51)" in r["problem"]
    # Nothing flown (no episode): nothing to hold the record to.
    assert check_record(full[:0], 100, 10_000_000, {}, True, flown=False)["complete"]


def test_a_step_the_plant_was_stopped_inside_is_not_a_lost_step():
    """The plant stopped (plant_silent) after publishing a step's state, before that
    step's commands came back: the last row has empty cells. That step was never flown,
    so the record is checked up to the one before; a gap earlier still counts, and a
    flight that ended on the plant's word gets no such allowance."""
    from types import SimpleNamespace
    from quad_bringup.verdict import _cut_off, _steps_flown
    table = _table(224)
    table[-1, 23] = np.nan
    f = SimpleNamespace(lockstep=True, status="plant_silent", table=table,
                        period_ns=10_000_000, plant={"outcome": "running"})
    steps = _steps_flown(f, 200)                 # its last status is older than its rows
    assert steps == 224 and _cut_off(f, steps) == 1
    assert check_record(table[:-1], steps - 1, 10_000_000, {"/torque": 224}, True)["complete"]
    # Ctrl-C: fly's "aborted" is not the plant's (a reset's); the plant was still running.
    ctrl_c = SimpleNamespace(**{**vars(f), "status": "aborted"})
    assert _steps_flown(ctrl_c, 200) == 224 and _cut_off(ctrl_c, 224) == 1
    ended = SimpleNamespace(**{**vars(f), "status": "finished", "plant": {"outcome": "finished"}})
    assert _steps_flown(ended, 224) == 224 and _cut_off(ended, 224) == 0
    assert _cut_off(SimpleNamespace(**{**vars(f), "lockstep": False}), 224) == 0
    table[-2, 23] = np.nan                       # two rows short: one is a real loss
    assert not check_record(table[:-1], 223, 10_000_000, {}, True)["complete"]


def test_check_record_of_a_realtime_flight_says_what_it_lost():
    """Real time steps at a fixed period too: every step t = k dt must have its row; what
    is lost is counted and its largest hole given in s. Empty cells (a late command) and
    the MCAP's stamps are not held against it."""
    full = _table(2000)
    r = check_record(full, 2000, 10_000_000, {}, False)
    assert r["complete"] and r["missing_steps"] == 0 and r["largest_hole_s"] == 0.0
    late = full.copy()
    late[5, 23] = np.nan
    assert check_record(late, 2000, 10_000_000, {"/thrust": 3}, False)["complete"]
    holed = np.delete(full, np.arange(600, 1116), axis=0)     # 516 steps, 5.16 s
    r = check_record(holed, 2000, 10_000_000, {}, False)
    assert not r["complete"] and r["missing_steps"] == 516
    assert r["largest_hole_s"] == pytest.approx(5.16, abs=1e-9)
    assert "lacks 516 of 2001 steps" in r["problem"] and "5.16 s" in r["problem"]
    # The last steps lost (the launcher stopped at the end) and the first.
    r = check_record(full[10:-30], 2000, 10_000_000, {}, False)
    assert r["missing_steps"] == 40 and r["largest_hole_s"] == pytest.approx(0.30, abs=1e-9)


# -- recordings ----------------------------------------------------------------------------
def _write_flight(path, steps=300, garbage_every=0):
    w = bag.BagWriter(path, chunk_size=4096)
    for topic, typ in (("/state", "nav_msgs/msg/Odometry"),
                       ("/reference", "trajectory_msgs/msg/MultiDOFJointTrajectory"),
                       ("/episode_time", "sensor_msgs/msg/TimeReference")):
        assert w.add_topic(topic, typ) == ""
    w.write("/episode_time", W.encode_time_reference(0, 0, "episode 1"))
    for k in range(steps):
        ns = k * 10_000_000
        st = VehicleState(ns * 1e-9, (0.001 * k, 0.0, 1.0))
        data = W.encode_state(ns, st)
        if garbage_every and k % garbage_every == 3:
            data = data[:40]                          # a truncated record
        w.write("/state", data)
        w.write("/reference", W.encode_reference(ns // 10**9, ns % 10**9,
                                                 Reference(ns * 1e-9, (0.0, 0.0, 1.0))))
    return w


def test_a_truncated_recording_is_made_readable_up_to_its_last_complete_chunk(tmp_path):
    src = tmp_path / "flight.mcap"
    w = _write_flight(src)
    w.flush()
    size = src.stat().st_size                         # chunks written so far, no summary
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: size - 1000])  # killed in the middle of a chunk
    w.close()
    assert not mcap_readable(cut)
    out = tmp_path / "recovered.mcap"
    info = recover_mcap(cut, out)
    assert mcap_readable(out) and info["channels"] == 3
    with open(out, "rb") as f:
        n = make_reader(f).get_summary().statistics.message_count
    with open(src, "rb") as f:
        total = make_reader(f).get_summary().statistics.message_count
    assert n == info["messages"] and 0 < n < total
    table, _ = bag.read_table(out)
    assert len(table) > 10 and np.array_equal(np.rint(table[:, 0] / 0.01),
                                              np.arange(len(table)))


def test_a_bad_record_costs_only_itself(tmp_path):
    path = tmp_path / "bad.mcap"
    _write_flight(path, steps=100, garbage_every=10).close()
    table, ft = bag.read_table(path)
    assert ft.bad_records == 10 and len(table) == 90


# -- the flight table ----------------------------------------------------------------------
def test_the_first_message_of_a_stamp_stays_and_a_different_second_is_counted():
    ft = FlightTable()
    good = W.encode_wrench(10_000_000, force=(0.0, 0.0, 17.0))
    other = W.encode_wrench(10_000_000, force=(0.0, 0.0, 30.0))
    assert ft.on_thrust(good) and ft.on_thrust(good) and ft.on_thrust(other)
    assert ft.data["thrust"][10_000_000] == 17.0 and ft.conflicts == 1
    assert ft.on_thrust(b"\x00\x01\x00\x00garbage") is False
    assert ft.on_thrust(W.encode_wrench(20_000_000, force=(0.0, 0.0, math.nan))) is False


# -- deadlines -----------------------------------------------------------------------------
def test_deadline_figures_count_latency_late_and_missed_steps():
    d = Deadlines()
    for k in range(100):
        d.sent(k, float(k))
        if k != 50:                                   # one state never answered
            d.answered(k, k + 0.001 * (k % 10 + 1))   # 1..10 ms
        d.applied(k - (1 if k % 25 == 0 else 0), k)   # 4 steps flew an older command
        d.tick(k * 0.01 + (0.02 if k == 60 else 0.0))
    f = d.figures(100)
    assert f["missed_states"] == 1 and f["late_steps"] == 4
    assert f["command_latency_ms_p50"] == pytest.approx(6.0)
    assert f["command_latency_ms_max"] == pytest.approx(10.0)
    assert f["command_latency_ms_p99"] == pytest.approx(10.0)
    assert f["max_loop_gap_ms"] == pytest.approx(30.0)

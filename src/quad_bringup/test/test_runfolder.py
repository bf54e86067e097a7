"""Run names, strict JSON, and the run folder's writers on a disk that refuses them."""
from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from quad_bringup.bag import BagWriter, RecordStream
from quad_bringup.runfolder import RowFile
from quad_bringup.metrics import COLUMNS
from quad_bringup.runfolder import RunNameError, check_name, disk_problem, write_json


@pytest.mark.parametrize("name", ["a\x00b", "..", ".", "../x", "a/b", "a\\b", "-x", ".x",
                                  "a\nb", "", "x" * 201])
def test_a_run_name_is_a_name(name):
    with pytest.raises(RunNameError):
        check_name(name)


def test_a_plain_name_passes():
    assert check_name("helix-30s_2") == "helix-30s_2"


def test_summaries_are_strict_json(tmp_path):
    write_json(tmp_path / "s.json", {"a": math.nan, "b": [math.inf, 1.0], "c": {"d": -math.inf}})
    text = (tmp_path / "s.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [None, 1.0], "c": {"d": None}}


def test_disk_errors_are_told_from_others():
    assert disk_problem(OSError(errno.ENOSPC, "x", "/r/f")) == "the disk is full (/r/f)"
    assert disk_problem(OSError(errno.EROFS, "x")) == "the file system is read-only"
    assert disk_problem(OSError(errno.EBADF, "x")) is None
    assert disk_problem(ValueError("x")) is None


@contextlib.contextmanager
def small_disk(where: Path, size: str = "64k"):
    if os.geteuid() != 0:
        pytest.skip("mounts a tmpfs: needs root")
    where.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                   check=True, capture_output=True)
    try:
        yield where
    finally:
        subprocess.run(["umount", str(where)], check=True, capture_output=True)


def rows(n, start=0):
    t = (np.arange(start, start + n) * 0.01)[:, None]
    return np.hstack([t, np.full((n, len(COLUMNS) - 1), 1.0 / 3.0)])


def test_flight_csv_on_a_full_disk_keeps_whole_rows_only(tmp_path):
    with small_disk(tmp_path / "d") as d:
        f = RowFile(d / "flight.csv")
        k = 0
        while f.append(rows(100, k)):
            k += 100
        assert f.error is not None and f.error.errno == errno.ENOSPC
        assert f.error.filename == str(d / "flight.csv")
        assert not f.append(rows(1, k))          # nothing after the refusal
        f.close()
        text = (d / "flight.csv").read_text()
        assert text.endswith("\n") and f.rows == k == len(text.splitlines()) - 1
        assert f.last_t == pytest.approx((k - 1) * 0.01)


def test_flight_csv_rows_are_written_as_savetxt_writes_them(tmp_path):
    f = RowFile(tmp_path / "flight.csv")
    r = rows(3)
    r[1, 5] = np.nan
    assert f.append(r)
    f.close()
    want = tmp_path / "want.csv"
    np.savetxt(want, r, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.9g")
    assert (tmp_path / "flight.csv").read_bytes() == want.read_bytes()


def test_a_record_the_disk_refuses_part_way_is_cut_back(tmp_path):
    with small_disk(tmp_path / "d") as d:
        s = RecordStream(d / "x.mcap")
        s.write(b"a" * 1000)
        with pytest.raises(OSError) as e:
            s.write(b"b" * (200 << 10))
        assert e.value.errno == errno.ENOSPC
        assert s.tell() == 1000 and (d / "x.mcap").stat().st_size == 1000
        s.close()


def test_a_chunk_ctrl_c_cuts_part_way_leaves_no_hole_before_the_next(tmp_path, monkeypatch):
    """Ctrl-C between two system calls of a chunk: the chunk is cut back, and the next one
    is written right after the last whole one (not where the cut one had got to)."""
    csv = RowFile(tmp_path / "flight.csv")
    rows = np.arange(2.0 * len(COLUMNS)).reshape(2, -1)
    assert csv.append(rows[:1])
    whole = (tmp_path / "flight.csv").read_bytes()
    real_write = os.write

    def interrupted(fd, data):
        real_write(fd, bytes(data)[:10])          # part of it reaches the file, then Ctrl-C
        raise KeyboardInterrupt
    monkeypatch.setattr(os, "write", interrupted)
    with pytest.raises(KeyboardInterrupt):
        csv.append(rows[1:])
    monkeypatch.setattr(os, "write", real_write)
    assert (tmp_path / "flight.csv").read_bytes() == whole
    assert csv.append(rows[1:])
    text = (tmp_path / "flight.csv").read_bytes()
    assert b"\x00" not in text and text.startswith(whole) and text.count(b"\n") == 3


def test_interrupts_are_held_while_rows_are_written():
    """fly writes flight.csv's rows with SIGINT and SIGTERM held: they take effect (as
    KeyboardInterrupt) once the rows are in, not halfway."""
    import signal
    from quad_bringup.launcher import _interrupts_held
    # fly's own SIGINT handler (Flight.set_environment), whatever this process inherited
    # (a test run started in the background by a script has SIGINT ignored).
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        done = []
        with pytest.raises(KeyboardInterrupt):
            with _interrupts_held():
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(1000):          # the handler runs between these bytecodes
                    pass
                done.append(True)
        assert done
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_an_mcap_writer_on_a_full_disk_stops_without_raising(tmp_path):
    with small_disk(tmp_path / "d", "128k") as d:
        w = BagWriter(d / "flight.mcap", chunk_size=16 << 10, compression="none")
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        sec = 0
        while w.failed is None and sec < 100_000:
            # a CDR Clock: encapsulation, then sec and nanosec
            w.write("/clock", b"\x00\x01\x00\x00" + sec.to_bytes(4, "little") + bytes(4)
                    + bytes(200))
            sec += 1
        assert w.failed is not None and w.failed.errno == errno.ENOSPC
        assert w.write("/clock", bytes(12)) == -1
        info = w.close()
        assert info["mcap_finished"] is False and info["mcap_chunks_kept"] >= 1
        assert info["mcap_bytes"] == (d / "flight.mcap").stat().st_size
        assert info["mcap_kept_until_s"] > 0


@pytest.mark.parametrize("code, outcome", [(errno.ENOSPC, "disk_full"),
                                           (errno.EDQUOT, "disk_full"),
                                           (errno.EROFS, "disk_error"),
                                           (errno.EACCES, "disk_error")])
def test_the_first_disk_error_names_the_outcome(tmp_path, code, outcome):
    from quad_bringup.runfolder import RunFolder
    run = RunFolder(tmp_path, RowFile(tmp_path / "flight.csv"))
    assert run.error() is None
    run.fail(OSError(code, os.strerror(code), str(tmp_path / "flight.csv")))
    run.fail(OSError(errno.EIO, "later"))                   # the first one counts
    status, message = run.outcome()
    assert status == outcome and message.endswith(f"({tmp_path / 'flight.csv'})")


def test_a_run_folder_deleted_under_its_open_files_is_noticed(tmp_path):
    import shutil

    from quad_bringup.runfolder import RunFolder
    d = tmp_path / "run"
    d.mkdir()
    run = RunFolder(d, RowFile(d / "flight.csv"))
    run.check_still_there()
    assert run.error() is None
    shutil.rmtree(d)
    assert run.csv.append(rows(3))                 # the open file still takes rows...
    run.check_still_there()                        # ...that nobody will ever read
    assert run.outcome() == ("disk_error", f"the run folder was deleted ({d})")
    assert run.kept({}) == "nothing (the run folder was deleted)"
    assert run.write_summary({"exit_status": "finished", "record": {}}) is False
    assert run.summary_problem == "summary.json not written: the run folder was deleted"
    run.csv.close()

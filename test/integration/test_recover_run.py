"""``recover`` and ``plot`` as a user runs them, on real run folders: a full disk, a
recover run twice, a flight.csv with a cut last line, a flight.mcap cut anywhere, and
hostile files. One flight (5 s, its own ROS domain) per module; every case works on a copy
of its folder made the way a killed launcher, a full disk or a user leaves it."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from flights import fly
from quad_bringup import bag
from quad_bringup.metrics import read_csv

MAGIC = bag.MAGIC


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("recover")
    p, run, s = fly(tmp, "base", "--duration", "5", "--no-plots")
    assert p.returncode == 0, p.stderr
    assert s["exit_status"] == "finished"
    shutil.rmtree(run / "logs")
    return run


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", ""])
    p.wait()
    return p.pid


def copy_run(src: Path, dst: Path, killed=True, mcap: bytes | None = None,
             csv: bytes | None = None, summary: dict | None = None) -> Path:
    """A copy of ``src``; ``killed``: its summary says running, with a launcher that is
    gone; ``mcap`` / ``csv``: the bytes those files hold instead."""
    shutil.copytree(src, dst)
    s = json.loads((dst / "summary.json").read_text())
    if killed:
        s.update(exit_status="running", launcher_pid=dead_pid())
    s.update(summary or {})
    (dst / "summary.json").write_text(json.dumps(s))
    if mcap is not None:
        (dst / "flight.mcap").write_bytes(mcap)
    if csv is not None:
        (dst / "flight.csv").write_bytes(csv)
    return dst


MODULES = {"recover": "quad_bringup.recover", "plot": "quad_bringup.plots"}


def run(tool: str, path, *args, timeout=300):
    return subprocess.run([sys.executable, "-m", MODULES[tool], str(path), *args],
                          capture_output=True, text=True, timeout=timeout)


def one_line(p) -> str:
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    return lines[0]


def snapshot(folder: Path) -> dict:
    return {str(f.relative_to(folder)): (hashlib.sha256(f.read_bytes()).hexdigest()
                                         if f.is_file() else "dir")
            for f in sorted(folder.rglob("*"))}


def top_level_records(data: bytes) -> list:
    """(opcode, start, end) of each record outside the chunks."""
    out, pos = [], len(MAGIC)
    while pos + 9 <= len(data) - len(MAGIC):
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((op, pos, pos + 9 + length))
        pos += 9 + length
    return out


# -- a full disk; recover twice ------------------------------------------------------------
@pytest.fixture
def small_disk(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    d = tmp_path / "disk"
    d.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1M", "tmpfs", str(d)], check=True)
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=True)


def fill(disk: Path) -> Path:
    f = disk / "fill"
    with open(f, "wb", buffering=0) as out:
        for size in (65536, 4096, 1):             # until not a byte more fits
            try:
                while True:
                    out.write(b"\0" * size)
            except OSError:
                pass
    return f


def test_recover_on_a_full_disk_leaves_the_folder_then_recovers_once_space_is_freed(
        flown, small_disk):
    data = (flown / "flight.mcap").read_bytes()
    chunks = [r for r in top_level_records(data) if r[0] == 0x06]
    cut = data[:(chunks[-1][1] + chunks[-1][2]) // 2]           # killed inside the last chunk
    r = copy_run(flown, small_disk / "run", mcap=cut)
    filler = fill(small_disk)
    before = snapshot(r)
    for tool in ("recover", "plot"):
        p = run(tool, r)
        assert p.returncode == 1 and "disk is full" in one_line(p), p.stderr
        assert snapshot(r) == before                            # left as it was
    filler.unlink()
    p = run("recover", r)
    assert p.returncode == 0, p.stderr
    assert (r / "flight.mcap.truncated").read_bytes() == cut    # the original, byte for byte
    assert bag.recording_state(r / "flight.mcap") is None
    table, _ = bag.read_table(r / "flight.mcap")
    csv = read_csv(flown / "flight.csv")
    assert 0 < len(table) < len(csv)
    np.testing.assert_allclose(table, csv[:len(table)], rtol=1e-8, atol=1e-12)
    assert (r / "flight.csv").read_bytes() == (flown / "flight.csv").read_bytes()
    s = json.loads((r / "summary.json").read_text())
    assert s["exit_status"] == "killed" and s["record"]["rows"] == len(csv)
    assert not [f for f in r.iterdir() if f.name.startswith(".")]   # no staging left
    done = snapshot(r)
    again = run("recover", r)
    assert again.returncode == 0 and "needs nothing" in one_line(again)
    assert snapshot(r) == done                                  # a second recover: a no-op


def test_recover_twice_never_makes_a_folder_worse(flown, tmp_path):
    data = (flown / "flight.mcap").read_bytes()
    text = (flown / "flight.csv").read_bytes()
    r = copy_run(flown, tmp_path / "run", mcap=data[:len(data) // 2], csv=text[:-40])
    first = run("recover", r)
    assert first.returncode == 0, first.stderr
    done = snapshot(r)
    second = run("recover", r)
    assert second.returncode == 0 and "needs nothing" in one_line(second)
    assert snapshot(r) == done
    assert (r / "flight.csv.truncated").read_bytes() == text[:-40]
    assert (r / "flight.mcap.truncated").read_bytes() == data[:len(data) // 2]


# -- a cut flight.csv ----------------------------------------------------------------------
def test_a_csv_with_a_cut_last_line_keeps_every_complete_row(flown, tmp_path):
    text = (flown / "flight.csv").read_bytes()
    rows = len(read_csv(flown / "flight.csv"))
    cut = text[:-40]                                  # killed inside the last row
    r = copy_run(flown, tmp_path / "run", csv=cut)
    (r / "flight.mcap").unlink()                      # as a --no-record flight leaves it
    p = run("recover", r)
    assert p.returncode == 0, p.stderr
    assert "cut last line dropped" in p.stderr and f"{rows - 1} -> {rows - 1} steps" in p.stderr
    s = json.loads((r / "summary.json").read_text())
    assert s["exit_status"] == "killed" and s["record"]["rows"] == rows - 1
    assert s["samples"] == rows - 1
    assert (r / "flight.csv.truncated").read_bytes() == cut
    assert (r / "flight.csv").read_bytes() == text[:text.rindex(b"\n", 0, len(cut)) + 1]
    # plot of a finished folder with a cut flight.csv draws the complete rows and says so
    f = copy_run(flown, tmp_path / "finished", killed=False, csv=cut)
    p = run("plot", f, "--out", str(tmp_path / "figs"))
    assert p.returncode == 0 and "cut" in one_line(p), p.stderr
    assert (tmp_path / "figs" / "fig5a_position.png").stat().st_size > 10_000


# -- a flight.mcap cut anywhere ------------------------------------------------------------
def cut_points(data: bytes) -> dict:
    recs = top_level_records(data)
    first = {}
    for op, start, end in recs:
        first.setdefault(op, (start, end))
    chunks = [r for r in recs if r[0] == 0x06]
    mid = lambda se: (se[0] + se[1]) // 2  # noqa: E731
    return {"in the magic": 3, "in the header": mid(first[0x01]),
            "in the first chunk": mid(chunks[0][1:]),
            "in the last chunk": mid(chunks[-1][1:]),
            "at the data end": first[0x0F][0],
            "in the summary's schemas": mid(first[0x03]),
            "in the summary's channels": mid(first[0x04]),
            "in the statistics": mid(first[0x0B]),
            "in the chunk index": mid(first[0x08]),
            "in the summary offsets": mid(first[0x0E]),
            "in the footer": mid(first[0x02]),
            "in the closing magic": len(data) - 3}


WHERE = ("in the magic", "in the header", "in the first chunk", "in the last chunk",
         "at the data end", "in the summary's schemas", "in the summary's channels",
         "in the statistics", "in the chunk index", "in the summary offsets", "in the footer",
         "in the closing magic")


@pytest.mark.parametrize("where", WHERE)
def test_an_mcap_cut_anywhere_recovers_to_one_readable_file_holding_flight_csv(
        flown, tmp_path, where):
    data = (flown / "flight.mcap").read_bytes()
    points = cut_points(data)
    off = points[where]
    r = copy_run(flown, tmp_path / "run", mcap=data[:off])
    p = run("recover", r)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert (r / "flight.mcap.truncated").read_bytes() == data[:off]
    with open(r / "flight.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    topics = [c.topic for c in summary.channels.values()]
    assert len(topics) == len(set(topics))                      # each channel once
    table, _ = bag.read_table(r / "flight.mcap")
    csv = read_csv(flown / "flight.csv")
    np.testing.assert_allclose(table, csv[:len(table)], rtol=1e-8, atol=1e-12)
    if off >= points["at the data end"]:
        assert len(table) == len(csv)                           # nothing lost
    assert (r / "flight.csv").read_bytes() == (flown / "flight.csv").read_bytes()


def test_plot_draws_an_mcap_cut_in_its_summary_without_writing_beside_it(flown, tmp_path):
    data = (flown / "flight.mcap").read_bytes()
    d = tmp_path / "rec"
    d.mkdir()
    (d / "flight.mcap").write_bytes(data[:cut_points(data)["in the summary's channels"]])
    p = run("plot", d / "flight.mcap", "--out", str(tmp_path / "figs"))
    assert p.returncode == 0, p.stderr
    assert "is cut" in one_line(p) and f"its {len(read_csv(flown / 'flight.csv'))} " \
        "complete steps" in p.stderr
    assert sorted(f.name for f in d.iterdir()) == ["flight.mcap"]
    assert (tmp_path / "figs" / "fig4_path3d.png").stat().st_size > 10_000


# -- hostile files -------------------------------------------------------------------------
def _summary_text(text):
    return lambda r: (r / "summary.json").write_text(text)


def _pid(value):
    def make(r):
        s = json.loads((r / "summary.json").read_text())
        s.update(exit_status="running", launcher_pid=value)
        (r / "summary.json").write_text(json.dumps(s))
    return make


def _mcap_dir(r):
    (r / "flight.mcap").unlink()
    (r / "flight.mcap").mkdir()


HOSTILE = {
    "summary a list": (_summary_text("[1, 2, 3]"), "JSON list"),
    "summary a string": (_summary_text('"finished"'), "JSON str"),
    "summary invalid JSON": (_summary_text('{"exit_status": '), "not valid JSON"),
    "launcher_pid 1e20": (_pid(1e20), "launcher_pid"),
    "launcher_pid -5": (_pid(-5), "launcher_pid"),
    "launcher_pid abc": (_pid("abc"), "launcher_pid"),
    "flight.mcap a folder": (_mcap_dir, "folder"),
    "flight.mcap random bytes": (lambda r: (r / "flight.mcap").write_bytes(os.urandom(4096)),
                                 "not an MCAP recording"),
    "flight.mcap empty": (lambda r: (r / "flight.mcap").write_bytes(b""), "empty"),
    "flight.mcap a pipe": (lambda r: ((r / "flight.mcap").unlink(),
                                      os.mkfifo(r / "flight.mcap")), "not a regular file"),
    "flight.csv a link to /dev/zero": (lambda r: ((r / "flight.csv").unlink(),
                                                  (r / "flight.csv").symlink_to("/dev/zero")),
                                       "not a regular file"),
    "summary.json a broken link": (lambda r: ((r / "summary.json").unlink(),
                                              (r / "summary.json").symlink_to(r / "nosuch")),
                                   "broken link"),
    "flight.csv garbage": (lambda r: (r / "flight.csv").write_text("t,x\n1,zz\n"),
                           "not a flight table"),
    "flight.csv garbage rows": (
        lambda r: (r / "flight.csv").write_bytes((r / "flight.csv").read_bytes()
                                                 + b"1,2,3\n"), "not a row"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_files_get_one_line_and_exit_2_and_change_nothing(flown, tmp_path, case):
    make, why = HOSTILE[case]
    r = copy_run(flown, tmp_path / "run", killed=False)
    make(r)
    before = snapshot(r)
    for tool in ("recover", "plot"):
        p = run(tool, r)
        assert p.returncode == 2 and why in one_line(p), (tool, p.stderr)
        assert snapshot(r) == before, tool


@pytest.mark.parametrize("content,why", [(None, "folder"), (b"", "empty"),
                                         (b"garbage" * 100, "not an MCAP recording")])
def test_plot_of_an_mcap_that_is_none_gets_one_line_and_exit_2(tmp_path, content, why):
    f = tmp_path / "x.mcap"
    if content is None:
        f.mkdir()
    else:
        f.write_bytes(content)
    p = run("plot", f)
    assert p.returncode == 2 and why in one_line(p), p.stderr


def test_a_run_path_that_does_not_exist_or_is_a_file_gets_one_line_and_exit_2(flown,
                                                                              tmp_path):
    for path in (tmp_path / "nosuch", flown / "flight.csv"):
        for tool in ("recover", "plot"):
            p = run(tool, path)
            assert p.returncode == 2, (tool, path, p.stderr)
            one_line(p)


def test_a_folder_still_being_flown_is_not_recovered_but_plot_draws_what_it_holds(flown,
                                                                                  tmp_path):
    data = (flown / "flight.mcap").read_bytes()
    text = (flown / "flight.csv").read_bytes()
    # A process whose command line names fly stands for the launcher still running.
    flier = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()", "fly"],
                             stdin=subprocess.PIPE)
    try:
        r = copy_run(flown, tmp_path / "run", mcap=data[:len(data) // 2], csv=text[:-40],
                     summary={"exit_status": "running", "launcher_pid": flier.pid})
        before = snapshot(r)
        p = run("recover", r)
        assert p.returncode == 2 and "still being flown" in one_line(p)
        p = run("plot", r, "--out", str(tmp_path / "figs"))
        assert p.returncode == 0, p.stderr
        assert snapshot(r) == before
    finally:
        flier.kill()
        flier.wait(10)

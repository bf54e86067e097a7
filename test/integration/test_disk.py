"""A run folder that survives its disk: ``fly`` on a full disk, on a file system turned
read-only, with its run folder deleted, with a name that is a path, and in an environment
rclpy cannot start in. Every case runs the launcher as a user does (its own processes, a
real file system mounted for the test and unmounted after it)."""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from harness import wait_for
from quad_bringup.graph import pick_domain_id, release_domain_id
from quad_bringup.metrics import COLUMNS

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="mounts file systems: needs root")


def _launcher(*args):
    return [sys.executable, "-m", "quad_bringup.launcher", *args]


@contextlib.contextmanager
def mounted(where: Path, *mount_args):
    """``mount *mount_args where`` for as long as the block runs."""
    where.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", *mount_args, str(where)], check=True, capture_output=True)
    try:
        yield where
    finally:
        if subprocess.run(["umount", str(where)], capture_output=True).returncode:
            subprocess.run(["umount", "-l", str(where)], capture_output=True)


def csv_rows(path: Path) -> list:
    """flight.csv's data rows; each must be whole (every column, a final newline)."""
    text = path.read_text()
    assert text.endswith("\n"), f"flight.csv ends in a cut row: {text[-120:]!r}"
    lines = text.splitlines()
    assert lines[0] == ",".join(COLUMNS)
    rows = [ln.split(",") for ln in lines[1:]]
    assert all(len(r) == len(COLUMNS) for r in rows)
    return rows


def assert_contiguous(rows, dt=0.01):
    steps = [round(float(r[0]) / dt) for r in rows]
    assert steps == list(range(len(steps))), "flight.csv has a hole"


def assert_clean(p):
    assert "Traceback" not in p.stderr and "Fatal Python error" not in p.stderr, p.stderr
    assert "terminate called" not in p.stderr, p.stderr


def incomplete_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if "THE RECORD IS INCOMPLETE" in ln]
    assert len(lines) == 1, stderr
    return lines[0]


def test_a_full_disk_ends_the_flight_as_disk_full_and_keeps_whole_rows(tmp_path):
    with mounted(tmp_path / "disk", "-t", "tmpfs", "-o", "size=1M", "tmpfs") as disk:
        p = subprocess.run(_launcher("--runs-dir", str(disk), "--name", "full", "--quiet",
                                     "--duration", "30", "--no-plots"),
                           capture_output=True, text=True, timeout=300)
        run = disk / "full"
        assert_clean(p)
        assert p.returncode == 1, p.stderr
        s = json.loads((run / "summary.json").read_text())      # the final one
        assert s["exit_status"] == "disk_full", s["exit_status"]
        assert "the disk is full" in s["message"]
        assert s["record"]["complete"] is False
        # The graph was stopped as usual: every node exited on SIGINT.
        assert set(s["node_exit_codes"].values()) == {0}, s["node_exit_codes"]
        rows = csv_rows(run / "flight.csv")
        assert 100 < len(rows) < 3001
        assert_contiguous(rows)
        line = incomplete_line(p.stderr)
        assert f"flight.csv holds {len(rows)} complete rows, t = 0.00..{float(rows[-1][0]):.2f}" \
            in line, line
        assert "summary.json written" in line
        assert s["mcap_finished"] is False and s["mcap_chunks_kept"] >= 1
        assert not (run / ".fly-reserve").exists()
        assert not list(run.glob(".*.tmp"))


def test_a_disk_too_full_for_the_figures_keeps_the_whole_record(tmp_path):
    # 700 KiB: a 2 s flight's flight.csv and flight.mcap (about 220 KiB) and the reserve
    # fit; its seven figures (about 500 KiB) do not.
    with mounted(tmp_path / "disk", "-t", "tmpfs", "-o", "size=700k", "tmpfs") as disk:
        p = subprocess.run(_launcher("--runs-dir", str(disk), "--name", "figs", "--quiet",
                                     "--duration", "2"),
                           capture_output=True, text=True, timeout=300)
        run = disk / "figs"
        assert_clean(p)
        assert p.returncode == 1, p.stderr
        s = json.loads((run / "summary.json").read_text())
        assert s["exit_status"] == "disk_full"
        assert s["message"].startswith("the figures could not be written: the disk is full")
        assert s["record"]["complete"] is True and s["mcap_finished"] is True
        assert len(csv_rows(run / "flight.csv")) == 201
        assert not list(run.glob("*.png")) and not (run / ".fly-reserve").exists()
        line = [ln for ln in p.stderr.splitlines() if ln.startswith("fly: disk_full: ")]
        assert len(line) == 1 and "flight.csv holds 201 complete rows" in line[0], p.stderr


def test_a_run_folder_deleted_mid_flight_is_disk_error(tmp_path):
    domain = pick_domain_id()
    run = tmp_path / "runs" / "gone"
    try:
        p = subprocess.Popen(_launcher("--runs-dir", str(tmp_path / "runs"), "--name", "gone",
                                       "--duration", "120", "--no-plots", "--domain-id",
                                       str(domain)),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            wait_for(lambda: (run / "flight.csv").exists()
                     and (run / "flight.csv").stat().st_size > 20_000, 120, "a few steps flown")
            shutil.rmtree(run)
            out, err = p.communicate(timeout=120)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
    finally:
        release_domain_id(domain)
    done = subprocess.CompletedProcess(p.args, p.returncode, out, err)
    assert_clean(done)
    assert p.returncode == 1, err
    assert "fly: disk_error the run folder was deleted" in err, err
    line = incomplete_line(err)
    assert "kept: nothing (the run folder was deleted)" in line
    assert "summary.json not written: the run folder was deleted" in line
    assert "nodes that did not exit cleanly" not in err, err
    assert not run.exists()                  # not made again behind the user's back


def test_a_file_system_turned_read_only_mid_flight_is_disk_error(tmp_path):
    # ext4 with errors=remount-ro, turned read-only by an error the kernel is told of, as
    # a failing disk does (a plain `mount -o remount,ro` is refused while files are open).
    image = tmp_path / "ext4.img"
    with open(image, "wb") as f:
        f.truncate(32 << 20)
    subprocess.run(["mkfs.ext4", "-q", str(image)], check=True, capture_output=True)
    with mounted(tmp_path / "disk", "-o", "loop,errors=remount-ro", str(image)) as disk:
        dev = Path(subprocess.run(["findmnt", "-n", "-o", "SOURCE", str(disk)], check=True,
                                  capture_output=True, text=True).stdout.strip()).name
        trigger = Path(f"/sys/fs/ext4/{dev}/trigger_fs_error")
        if not trigger.exists():
            pytest.skip(f"no {trigger}")
        run = disk / "ro"
        p = subprocess.Popen(_launcher("--runs-dir", str(disk), "--name", "ro", "--quiet",
                                       "--duration", "120", "--no-plots"),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            wait_for(lambda: (run / "flight.csv").exists()
                     and (run / "flight.csv").stat().st_size > 20_000, 120, "a few steps flown")
            trigger.write_text("test: read-only mid-flight\n")
            out, err = p.communicate(timeout=120)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        done = subprocess.CompletedProcess(p.args, p.returncode, out, err)
        assert_clean(done)
        assert p.returncode == 1, err
        assert "read-only" in err
        line = incomplete_line(err)
        rows = csv_rows(run / "flight.csv")
        assert_contiguous(rows)
        assert f"flight.csv holds {len(rows)} complete rows" in line, line
        # Nothing can be written any more, the final summary neither, and the line says so.
        assert "summary.json not written: the file system is read-only" in line, line


@pytest.mark.parametrize("name", ["../escaped", "a/b", "-x", ".."])
def test_a_run_name_that_is_not_a_name_is_refused_before_anything_is_made(tmp_path, name):
    runs = tmp_path / "somewhere" / "runs"
    p = subprocess.run(_launcher(f"--name={name}", "--runs-dir", str(runs), "--duration", "1"),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--name" in lines[0], p.stderr
    assert not (tmp_path / "somewhere").exists()


ENVIRONMENTS = {
    "no_home": ({"HOME": None}, "HOME is not set"),
    "rmw_not_installed": ({"RMW_IMPLEMENTATION": "rmw_nosuch_cpp"},
                          "RMW_IMPLEMENTATION 'rmw_nosuch_cpp' is not installed"),
    # Seen by rcl only: the run folder is made, then removed again.
    "sros2_keystore_missing": ({"ROS_SECURITY_ENABLE": "true",
                                "ROS_SECURITY_STRATEGY": "Enforce",
                                "ROS_SECURITY_KEYSTORE": "/nonexistent"},
                               "fly: cannot start ROS: failed to initialize rcl"),
}


@pytest.mark.parametrize("case", sorted(ENVIRONMENTS))
def test_an_environment_rclpy_cannot_start_in_is_one_line_and_exit_2(tmp_path, case):
    change, expect = ENVIRONMENTS[case]
    env = dict(os.environ)
    for k, v in change.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    for k in ("ROS_HOME", "ROS_LOG_DIR"):
        if "HOME" in change:
            env.pop(k, None)
    runs = tmp_path / "runs"
    p = subprocess.run(_launcher("--runs-dir", str(runs), "--duration", "1"), env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and expect in lines[0], p.stderr
    assert not runs.exists() or not any(runs.iterdir())


def test_the_environments_domain_id_is_not_the_graphs(tmp_path):
    # fly flies in a domain of its own (--domain-id, or a free one), which it gives the
    # graph: an out-of-range ROS_DOMAIN_ID in the environment is never used.
    env = dict(os.environ, ROS_DOMAIN_ID="999")
    p = subprocess.run(_launcher("--runs-dir", str(tmp_path), "--name", "d", "--quiet",
                                 "--duration", "1", "--no-plots"), env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert s["exit_status"] == "finished" and 1 <= s["ros_domain_id"] <= 101

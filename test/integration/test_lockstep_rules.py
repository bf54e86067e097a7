"""The lockstep protocol's rules (quad_core.lockstep) with real processes: a stopped plant,
a tumbling vehicle, an intruder there before the start, a vehicle that drifts off.
docs/design.md (Lockstep) says what each rule is."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from flights import fly, launch, node_pid, summary, under_way
from harness import wait_for
from quad_bringup.graph import graph_env, pick_domain_id, release_domain_id
from quad_core.dds import dds_profile

TOOLS = Path(__file__).parent / "tools"


def _fly(tmp_path, name, *args, profile=None, stop_plant_for=0.0):
    """A flight; with ``stop_plant_for`` its plant is stopped (kill -STOP) that long once
    the flight is under way, then continued. Returns (launcher, stderr, summary)."""
    domain = pick_domain_id()
    try:
        launcher = launch(tmp_path, name, domain, *args, "--quiet", profile=profile)
        if stop_plant_for:
            wait_for(lambda: under_way(tmp_path, name), 120, "the flight to be under way")
            plant = wait_for(lambda: node_pid(b"/lib/quad_sim/plant", domain), 30, "the plant")
            os.kill(plant, signal.SIGSTOP)
            try:
                time.sleep(stop_plant_for)      # the fault itself: the plant stands still
            finally:
                os.kill(plant, signal.SIGCONT)
        out, err = launcher.communicate(timeout=600)
    finally:
        release_domain_id(domain)
    return launcher, err, summary(tmp_path, name)


def _long_lease_profile(tmp_path) -> Path:
    """The stack's Fast DDS profile with the default participant lease (20 s) instead of
    3 s: a participant stopped for longer than a peer's lease and back before its own has
    expired is not always rediscovered with its endpoints by Fast DDS (eProsima/Fast-DDS
    issues 155, 457: no data ever flows again), which is not the rule under test here."""
    text = Path(dds_profile()).read_text()
    old = "<leaseDuration><sec>3</sec>"
    assert old in text
    out = tmp_path / "fastdds_lease20.xml"
    out.write_text(text.replace(old, "<leaseDuration><sec>20</sec>"))
    return out


def test_a_plant_stopped_for_longer_than_its_command_timeout_resumes_to_the_same_flight(
        tmp_path):
    """kill -STOP of the plant for 6 s in a 40 s flight, then kill -CONT: the plant's own
    stall is not the controllers' silence (command_timeout 5 s); the answers that came
    meanwhile are taken and the flight is the unstopped flight, to the byte."""
    profile = _long_lease_profile(tmp_path)
    p, err, s = _fly(tmp_path, "clean", "--duration", "40", profile=profile)
    assert p.returncode == 0 and s["record"]["complete"], err[-2000:]
    p, err, s = _fly(tmp_path, "stopped", "--duration", "40", profile=profile,
                     stop_plant_for=6.0)
    assert p.returncode == 0, (s["exit_status"], s["message"], err[-3000:])
    assert s["exit_status"] == "finished" and s["record"]["complete"], (s["message"], s["record"])
    assert (tmp_path / "stopped" / "flight.csv").read_bytes() == \
        (tmp_path / "clean" / "flight.csv").read_bytes()


def test_a_tumbling_flight_has_a_complete_record(tmp_path):
    """Started upside down, the vehicle tumbles at the first step: the episode ends as
    tumbled, and its last state is recorded like a finished flight's."""
    p, run, s = fly(tmp_path, "tumble", "--duration", "5", "--no-plots",
                    "--set", "plant.initial_euler=[3.0, 0.0, 0.0]")
    assert p.returncode == 1, p.stderr[-2000:]
    assert s["exit_status"] == "tumbled", (s["exit_status"], s["message"])
    assert s["record"]["complete"], s["record"]
    assert s["steps"] >= 1 and s["record"]["rows"] == s["steps"] + 1
    assert "THE RECORD IS INCOMPLETE" not in p.stderr
    assert all(n == s["steps"] + 1 for n in s["record"]["mcap_stamps"].values()), s["record"]


def test_an_intruder_there_before_the_start_is_named_and_the_start_is_held(tmp_path):
    """A foreign state publisher running before ./quad fly, never leaving: within
    startup_timeout the flight ends naming it, on the console and in the summary, and the
    time is counted as held."""
    domain = pick_domain_id()
    try:
        intruder = subprocess.Popen(
            [sys.executable, str(TOOLS / "intruder.py"), "--topics", "state", "--seconds", "1",
             "--max-wait", "120"], env=graph_env(domain), stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        try:
            launcher = launch(tmp_path, "intruded", domain, "--duration", "5",
                               "--set", "plant.startup_timeout=10.0")
            out, err = launcher.communicate(timeout=300)
        finally:
            intruder.send_signal(signal.SIGINT)
            intruder.communicate(timeout=30)
    finally:
        release_domain_id(domain)
    s = summary(tmp_path, "intruded")
    assert launcher.returncode == 1, err[-3000:]
    assert s["exit_status"] == "command_timeout"
    assert "foreign publishers on /state from /intruder" in s["message"], s["message"]
    assert "foreign publishers on /state from /intruder" in err        # the console
    assert "/intruder" in s["record"]["foreign_publishers_seen"]
    assert s["held_for_foreign_publishers_s"] > 5.0


def test_a_vehicle_that_drifts_off_is_told_apart_from_one_that_tracks(tmp_path):
    """An upward wind beyond the vehicle's weight: the flight runs its course (finished, as
    the plant sees it), and fly says it ended far off the reference (exit 1)."""
    p, run, s = fly(tmp_path, "blown", "--duration", "8", "--no-plots",
                    "--set", "plant.wind_force=[0.0, 0.0, 20.0]")
    assert s["flight_outcome"] == "finished", (s["exit_status"], s["message"])
    assert s["far_off"] and s["final_position_error_m"] > 10.0, s["final_position_error_m"]
    assert p.returncode == 1 and s["exit_status"] == "far_off", (s["exit_status"], p.returncode)
    assert "m off the reference" in s["message"]
    p, run, s = fly(tmp_path, "calm", "--duration", "8", "--no-plots")
    assert p.returncode == 0 and s["exit_status"] == "finished"
    assert not s["far_off"] and s["final_position_error_m"] < 0.01

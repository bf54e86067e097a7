"""Faults fly must notice with real processes: a plant that goes silent (kill -STOP beyond
the DDS lease) and a real-time record with a hole (the launcher itself stopped for 5 s).
docs/faults.md says what fly does for each."""
from __future__ import annotations

import os
import signal
import time

from flights import launch, node_pid, summary, under_way
from harness import wait_for
from quad_bringup.graph import pick_domain_id, release_domain_id
from quad_bringup.supervision import PLANT_SILENT
from quad_bringup.verdict import RECORD_INCOMPLETE


def _continue(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGCONT)
    except ProcessLookupError:
        pass                             # stopped, then killed by fly's stop_all: gone


def test_a_plant_that_goes_silent_ends_the_flight_instead_of_waiting_for_the_timeout(
        tmp_path):
    """kill -STOP of the plant in a 60 s lockstep flight, never continued while fly runs:
    no status or state for command_timeout + the DDS lease ends the flight as
    plant_silent (long before --timeout), the other nodes stop on SIGINT, the plant has
    to be killed, and the console says why."""
    domain = pick_domain_id()
    plant = None
    try:
        launcher = launch(tmp_path, "silent", domain, "--duration", "60", "--quiet")
        wait_for(lambda: under_way(tmp_path, "silent"), 120, "the flight to be under way")
        plant = wait_for(lambda: node_pid(b"/lib/quad_sim/plant", domain), 30, "the plant")
        os.kill(plant, signal.SIGSTOP)
        # The bound: far below the default --timeout (3600 s) fly would otherwise wait.
        out, err = launcher.communicate(timeout=300)
        plant_left = node_pid(b"/lib/quad_sim/plant", domain)
    finally:
        if plant is not None:
            _continue(plant)
        release_domain_id(domain)
    s = summary(tmp_path, "silent")
    assert launcher.returncode == 1, err[-3000:]
    assert s["exit_status"] == PLANT_SILENT, (s["exit_status"], s["message"])
    assert "the plant said nothing for" in s["message"] and "DDS lease 3 s" in s["message"]
    assert f"fly: {PLANT_SILENT}: the plant said nothing" in err          # the console
    codes = s["node_exit_codes"]                  # package/executable -> exit code
    assert codes["quad_sim/plant"] is None, codes  # still stopped: killed by stop_all
    assert all(c == 0 for n, c in codes.items() if n != "quad_sim/plant"), codes  # SIGINT
    # The record holds what the plant flew before it stopped (its last status is older).
    assert s["record"]["complete"] and s["record"]["rows"] > 1, s["record"]
    assert plant_left is None


def test_a_realtime_record_with_a_hole_says_what_it_lost(tmp_path):
    """kill -STOP of the launcher for 5 s in a 20 s real-time flight, then kill -CONT: the
    plant flew on at its period, the launcher was dropped from discovery (lease 3 s) and
    missed steps. The record says how many and the largest hole, record.complete is
    false, the console says THE RECORD IS INCOMPLETE, and the exit code is 1."""
    domain = pick_domain_id()
    try:
        launcher = launch(tmp_path, "holed", domain, "--mode", "realtime", "--duration", "20",
                          "--quiet")
        wait_for(lambda: under_way(tmp_path, "holed"), 120, "the flight to be under way")
        os.kill(launcher.pid, signal.SIGSTOP)
        try:
            time.sleep(5.0)              # the fault itself: the launcher stands still
        finally:
            os.kill(launcher.pid, signal.SIGCONT)
        out, err = launcher.communicate(timeout=300)
    finally:
        release_domain_id(domain)
    s = summary(tmp_path, "holed")
    r = s["record"]
    assert s["flight_outcome"] == "finished", (s["exit_status"], s["message"], err[-3000:])
    assert not r["complete"] and r["missing_steps"] > 0, r
    assert r["expected_rows"] == s["steps"] + 1
    assert r["rows"] == r["expected_rows"] - r["missing_steps"], r
    assert 0.0 < r["largest_hole_s"] <= r["missing_steps"] * s["control_period_s"] + 1e-9, r
    assert f"lacks {r['missing_steps']} of {r['expected_rows']} steps" in r["problem"]
    assert s["exit_status"] == RECORD_INCOMPLETE and launcher.returncode == 1
    assert f"THE RECORD IS INCOMPLETE: {r['problem']}" in err

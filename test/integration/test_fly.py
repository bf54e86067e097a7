"""The product's main job end to end: the launcher flies the graph and writes a run folder."""
from __future__ import annotations

import csv

import numpy as np
from flights import fly, fly_at_once
from quad_backstepping.backstepping import BacksteppingController
from quad_mpc.mpc import LpvMpc
from quad_sim import inprocess
from quad_sim.plant import Plant
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import Helix
from stack_config import tuned_gains, tuned_mpc


def test_helix_30s_over_the_graph_tracks_within_a_third_of_a_millimetre(tmp_path):
    p, run, s = fly(tmp_path, "helix", "--duration", "30")
    assert p.returncode == 0, p.stderr
    assert s["exit_status"] == "finished"
    assert set(s["node_exit_codes"].values()) == {0}
    assert s["samples"] == 3001
    # Measured 0.13 / 0.11 / 0.0003 mm (the same as over 200 s).
    for ax, bound in (("x", 3e-4), ("y", 3e-4), ("z", 1e-5)):
        assert s[f"max_abs_err_{ax}"] <= bound, (ax, s[f"max_abs_err_{ax}"])
    assert s["max_tilt_deg"] <= 35.0 + 1e-6
    # Memory: every node's RSS is flat from 10 s to 30 s of flight (measured over 200 s:
    # +0.1 to +0.3 MiB per node; a leak of 1 KiB per step would add 2 MiB here).
    rss = s["rss_mb"]
    assert set(rss) == {"quad_sim/plant", "quad_trajectory/reference",
                        "quad_backstepping/controller", "quad_mpc/controller", "launcher"}
    for name, r in rss.items():
        if name != "launcher":
            assert 10.0 < r["start"] and r["end"] - r["start"] < 2.0, (name, r)
    with open(run / "flight.csv") as f:
        rows = list(csv.DictReader(f))
    assert float(rows[0]["z"]) == -1.0 and float(rows[-1]["t"]) == 30.0
    for fig in ("fig4_path3d", "fig5a_position", "fig5b_attitude", "fig6a_velocity",
                "fig6b_inputs", "fig7a_position_error", "fig7b_attitude_error"):
        assert (run / f"{fig}.png").stat().st_size > 10_000


def test_two_launches_at_once_do_not_interfere_and_fly_identically(tmp_path):
    # Each launch claims its own ROS domain and discovers on localhost only; crosstalk
    # would pair one graph's ticks with the other's commands and the flights would differ.
    runs = fly_at_once(tmp_path, ("a", "b"), "--duration", "5", "--no-plots")
    a, b = runs["a"], runs["b"]
    assert a[0].returncode == 0 and b[0].returncode == 0, (a[0].stderr, b[0].stderr)
    assert a[2]["ros_domain_id"] != b[2]["ros_domain_id"]
    assert a[2]["exit_status"] == b[2]["exit_status"] == "finished"
    assert a[2]["plant_refused_inputs"] == b[2]["plant_refused_inputs"] == 0
    assert (a[1] / "flight.csv").read_bytes() == (b[1] / "flight.csv").read_bytes()
    # A gains file (what ./quad tune writes) changes the flight.
    gains = tmp_path / "gains.yaml"
    gains.write_text("/**:\n  ros__parameters:\n    k3: 2.0\n    k4: 2.0\n")
    c = fly(tmp_path, "c", "--duration", "5", "--no-plots", "--gains", str(gains))
    assert c[0].returncode == 0
    assert c[2]["max_abs_err_x"] > 10 * a[2]["max_abs_err_x"]       # softer x loop


def test_realtime_mode_is_paced_by_the_wall_clock(tmp_path):
    p, run, s = fly(tmp_path, "rt", "--mode", "realtime", "--duration", "2", "--no-plots")
    assert p.returncode == 0, p.stderr
    assert s["exit_status"] == "finished"
    assert s["wall_time_s"] >= 1.9          # never faster than the wall clock
    # It flies the lockstep flight: the same stack composed in one process. Measured: equal
    # to the bit, or 5 cm off when the first command came a step late (the start is
    # saturated); a vehicle that did not follow would be metres off.
    rows = np.genfromtxt(run / "flight.csv", delimiter=",", names=True)
    solo = inprocess.fly(Plant(PAPER), Helix(), BacksteppingController(
        PAPER.mass, PAPER.gravity, tuned_gains()), LpvMpc(tuned_mpc()), 2.0, 0.01).arrays()
    assert len(rows) == len(solo["pos"]) == 201
    got = np.column_stack([rows["x"], rows["y"], rows["z"]])
    assert np.max(np.abs(got - solo["pos"])) < 0.1
    assert rows["z"][-1] > 2.0              # climbed from -1 m to the helix

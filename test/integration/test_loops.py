"""Every position loop with every attitude loop over DDS (``./quad fly --position P
--attitude A``): each pair's lockstep flight is the flight of the same laws composed in one
process (quad_sim.inprocess.fly, with the laws each registered loop's own ``build`` makes of
the configs' values), the record is whole and the nodes are the pair's; and each new law holds
a hover from an offset."""
from __future__ import annotations

import numpy as np
import pytest

from flights import fly as fly_graph
from quad_bringup.metrics import IDX
from quad_bringup.preflight import merged_values
from quad_bringup.recorder import read_csv
from quad_core.contract import ATTITUDE_LOOP, POSITION_LOOP, loop
from quad_sim.inprocess import fly
from quad_sim.plant_node import build_plant
from quad_trajectory.trajectory_node import build as build_reference

PERIOD = 0.01


def in_process(position: str, attitude: str, duration: float, sets: dict) -> np.ndarray:
    """Positions (n, 3) of the pair flown in one process with the graph's parameters."""
    def law(role, name):
        lp = loop(role, name)
        return lp.law(merged_values(lp.node, "tuned", overrides=sets.get(lp.node, {})))
    pos, att = law(POSITION_LOOP, position), law(ATTITUDE_LOOP, attitude)
    plant_v = merged_values("plant", "tuned", overrides={"duration": str(duration),
                                                         **sets.get("plant", {})})
    ref_v = merged_values("reference", "tuned", overrides=sets.get("reference", {}))
    log = fly(build_plant(plant_v), build_reference(ref_v), pos, att, duration, PERIOD,
              tuple(plant_v["initial_position"]), tuple(plant_v["initial_euler"]))
    assert log.outcome == "finished"
    return np.asarray(log.pos)


@pytest.mark.parametrize("position, attitude", [
    ("se3", "se3"), ("pid", "pid"), ("se3", "mpc"), ("pid", "se3"), ("backstepping", "pid")])
def test_a_pair_over_dds_flies_as_its_laws_do_in_one_process(tmp_path, position, attitude):
    p, run, s = fly_graph(tmp_path, "f", "--position", position, "--attitude", attitude,
                    "--duration", "8", "--no-plots")
    assert p.returncode == 0, p.stderr[-3000:]
    assert s["exit_status"] == "finished" and s["record"]["complete"], s["record"]
    assert (s["position_loop"], s["attitude_loop"]) == (position, attitude)
    names = {loop(POSITION_LOOP, position).package, loop(ATTITUDE_LOOP, attitude).package}
    assert all(v == 0 for v in s["node_exit_codes"].values()), s["node_exit_codes"]
    assert {k.split("/")[0] for k in s["node_exit_codes"]} >= names
    table = read_csv(run / "flight.csv")
    assert len(table) == 801
    want = in_process(position, attitude, 8.0, {})
    got = table[:, [IDX["x"], IDX["y"], IDX["z"]]]
    assert np.max(np.abs(got - want)) < 1e-6, np.max(np.abs(got - want))


@pytest.mark.parametrize("position, attitude", [("se3", "se3"), ("pid", "pid")])
def test_a_new_pair_holds_a_hover_from_an_offset(tmp_path, position, attitude):
    p, run, s = fly_graph(tmp_path, "h", "--position", position, "--attitude", attitude,
                    "--duration", "12", "--no-plots", "--set", "reference.trajectory=hover",
                    "--set", "reference.position=[1.0, -1.0, 2.0]",
                    "--set", "reference.step_position=[1.0, -1.0, 2.0]")
    assert p.returncode == 0, p.stderr[-3000:]
    for ax in "xyz":
        assert s[f"max_abs_err_{ax}"] < 0.01, (ax, s[f"max_abs_err_{ax}"])
    assert s["max_tilt_deg"] < 40.0


DISTURBED = {"wind_force": "[1.0, 0.5, 0.0]", "gust_std": "0.5", "mass_scale": "1.2",
             "inertia_scale": "1.2", "position_noise": "0.001", "velocity_noise": "0.005",
             "attitude_noise": "0.001", "rate_noise": "0.005", "seed": "5"}


def test_the_offset_free_option_over_dds_holds_the_disturbance_set_within_1_cm(tmp_path):
    """backstepping.disturbance_observer:=true on the graph: the flight of the in-process
    law (docs/offset_free.md), and within 1 cm after 5 s under wind, gusts, noise and
    +20 % mass and inertia."""
    sets = {"plant": DISTURBED, "backstepping": {"disturbance_observer": "true"}}
    args = [a for k, v in DISTURBED.items() for a in ("--set", f"plant.{k}={v}")]
    p, run, s = fly_graph(tmp_path, "o", "--duration", "12", "--no-plots", *args,
                    "--set", "backstepping.disturbance_observer=true")
    assert p.returncode == 0, p.stderr[-3000:]
    assert s["record"]["complete"]
    for ax in "xyz":
        assert s[f"max_abs_err_{ax}"] < 0.01, (ax, s[f"max_abs_err_{ax}"])
    table = read_csv(run / "flight.csv")
    want = in_process("backstepping", "mpc", 12.0, sets)
    got = table[:, [IDX["x"], IDX["y"], IDX["z"]]]
    assert np.max(np.abs(got - want)) < 1e-6, np.max(np.abs(got - want))

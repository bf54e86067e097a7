"""The comparison campaign's matrix, metrics and tables; what a GA gene vector means."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from quad_bringup.metrics import COLUMNS, IDX
from quad_ga_tuner import campaign as C
from quad_ga_tuner.space import GeneSpace


def test_the_matrix_is_every_pair_trajectory_condition_and_seed():
    pairs = C.parse_pairs("backstepping+mpc,se3+mpc")
    eps = C.matrix(pairs, ["helix", "figure8"], ["nominal", "disturbed"], 3, first_seed=5)
    assert len(eps) == 2 * 2 * 2 * 3
    assert len({e.key() for e in eps}) == len(eps)
    assert eps[0].key() == "backstepping+mpc/helix/nominal/5"
    assert {e.seed for e in eps} == {5, 6, 7}


@pytest.mark.parametrize("text, why", [
    ("backstepping", r"POSITION\+ATTITUDE"), ("nope+mpc", "no position loop 'nope'"),
    ("se3+nope", "no attitude loop 'nope'"), ("se3+se3,se3+se3", "twice")])
def test_a_bad_pair_is_refused_with_the_reason(text, why):
    with pytest.raises(ValueError, match=why):
        C.parse_pairs(text)


def test_unknown_trajectories_and_conditions_are_named():
    with pytest.raises(ValueError, match="unknown condition windy"):
        C.parse_names("nominal,windy", C.CONDITIONS, "condition")


def test_the_seed_draws_the_initial_state_within_its_bounds_and_the_same_each_time():
    draws = [C.initial_state(s) for s in range(200)]
    assert C.initial_state(7) == C.initial_state(7)
    assert C.initial_state(7) != C.initial_state(8)
    pos = np.array([d[0] for d in draws])
    ang = np.array([d[1] for d in draws])
    assert np.all(np.abs(pos - C.START) <= C.START_OFFSET)
    assert np.all(np.abs(ang[:, :2]) <= C.START_ANGLE) and np.all(ang[:, 2] == 0.0)
    # a uniform draw uses its range
    assert np.ptp(pos, axis=0).min() > 1.5 * C.START_OFFSET


def test_every_episode_sets_the_same_parameters_so_order_does_not_matter():
    keys = None
    for traj in C.TRAJECTORIES:
        for cond in C.CONDITIONS:
            p = C.episode_params(C.Episode("se3", "se3", traj, cond, 3), 20.0)
            k = (set(p["plant"]), set(p["reference"]))
            keys = keys or k
            assert k == keys, (traj, cond)
            assert p["plant"]["seed"] == 3 and p["plant"]["duration"] == 20.0
    nominal = C.episode_params(C.Episode("se3", "se3", "helix", "nominal", 1), 20.0)
    assert nominal["plant"]["mass_scale"] == 1.0 and nominal["plant"]["gust_std"] == 0.0


def test_the_sensors_condition_is_disturbed_on_the_estimator_without_white_state_noise():
    from quad_core.contract import ESTIMATORS
    assert C.estimator("sensors") in ESTIMATORS
    assert [c for c in C.CONDITIONS if C.estimator(c)] == ["sensors", "sensors_nominal",
                                                           "sensors_light"]
    ep = lambda cond: C.episode_params(C.Episode("se3", "se3", "helix", cond, 4), 20.0)
    sensors, disturbed = ep("sensors")["plant"], ep("disturbed")["plant"]
    for k in ("wind_force", "gust_std", "gust_time_constant", "mass_scale",
              "inertia_scale", "seed", "initial_position", "initial_euler"):
        assert sensors[k] == disturbed[k], k
    assert disturbed["mass_scale"] == 1.2 and disturbed["gust_std"] > 0.0
    for k in ("position_noise", "velocity_noise", "attitude_noise", "rate_noise"):
        assert disturbed[k] > 0.0 and sensors[k] == 0.0, k
    # the plant's sensors are read-only: the graph is started with them (episode_task)
    assert "sensors" not in sensors


def test_the_sensors_nominal_condition_is_nominal_on_the_estimator():
    """The issue's "1 cm nominal" on the estimator: every plant parameter as nominal (no
    wind, gusts, mass error or white state noise), the estimator between the sensors and
    the loops; and "sensors" is "disturbed" without its white state noise, nothing else."""
    ep = lambda cond: C.episode_params(C.Episode("pid", "pid", "figure8", cond, 6), 20.0)
    assert ep("sensors_nominal") == ep("nominal")
    assert C.estimator("sensors_nominal") == C.estimator("sensors") != ""
    assert C.estimator("nominal") == ""
    disturbed = C.CONDITIONS["disturbed"]
    assert C.CONDITIONS["sensors"] == {k: v for k, v in disturbed.items()
                                       if k not in C.STATE_NOISE}
    assert set(C.STATE_NOISE) <= set(disturbed)


def test_the_sensors_light_condition_is_the_other_side_of_the_mass_error():
    """"±20 % mass" on the estimator: sensors_light is sensors with the light condition's
    scales (true mass and inertia 0.8 of the model's), the same wind and gusts."""
    ep = lambda cond: C.episode_params(C.Episode("pid", "pid", "helix", cond, 3), 20.0)
    light, heavy = ep("sensors_light")["plant"], ep("sensors")["plant"]
    assert (light["mass_scale"], light["inertia_scale"]) == (0.8, 0.8)
    assert (heavy["mass_scale"], heavy["inertia_scale"]) == (1.2, 1.2)
    assert {k: v for k, v in light.items() if not k.endswith("_scale")} == \
        {k: v for k, v in heavy.items() if not k.endswith("_scale")}
    assert C.estimator("sensors_light") == C.estimator("sensors")


def test_a_graph_with_the_estimator_turns_the_plant_sensors_on_at_its_schedule():
    from quad_bringup.preflight import ESTIMATOR_SHARES, estimator_overrides, merged_values
    plant = {"autostart": "false", "pose_period": "0.04"}
    est = estimator_overrides("tuned", plant)
    assert plant["sensors"] == "true" and set(est) == set(ESTIMATOR_SHARES)
    values = merged_values("plant", "tuned", overrides=plant)
    assert {k: float(v) for k, v in est.items()} == {k: values[k] for k in ESTIMATOR_SHARES}
    assert float(est["pose_period"]) == 0.04
    merged_values("estimator", "tuned", overrides=est)


def test_the_parameters_are_what_the_nodes_accept():
    from quad_bringup.preflight import merged_values
    for traj in C.TRAJECTORIES:
        for cond in C.CONDITIONS:
            p = C.episode_params(C.Episode("pid", "mpc", traj, cond, 2), 12.0)
            merged_values("plant", "tuned", overrides={k: yaml.safe_dump(v).strip()
                                                       if not isinstance(v, str) else v
                                                       for k, v in p["plant"].items()})
            merged_values("reference", "tuned", overrides={
                k: yaml.safe_dump(v).strip() if not isinstance(v, str) else v
                for k, v in p["reference"].items()})


def table(t, err, u1=17.658, tau=(0.0, 0.0, 0.0), roll=0.0):
    tab = np.zeros((len(t), len(COLUMNS)))
    tab[:, IDX["t"]] = t
    tab[:, IDX["x_ref"]] = err[:, 0]
    tab[:, IDX["y_ref"]] = err[:, 1]
    tab[:, IDX["z_ref"]] = err[:, 2]
    tab[:, IDX["u1"]] = u1
    tab[:, IDX["u2"]], tab[:, IDX["u3"]], tab[:, IDX["u4"]] = tau
    tab[:, IDX["roll"]] = roll
    return tab


def test_episode_metrics_of_a_known_flight():
    t = np.arange(0, 1001) * 0.01                      # 10 s
    err = np.zeros((len(t), 3))
    err[:, 0] = np.where(t < 5.0, 1.0, 0.003)          # 1 m before 5 s, 3 mm after
    err[:, 1] = np.where(t < 5.0, 0.0, -0.004)         # 4 mm after: |e| = 5 mm
    m = C.episode_metrics(table(t, err, u1=17.658 + 2.0, tau=(0.3, 0.4, 0.0),
                                roll=math.radians(20.0)),
                          {"outcome": "finished", "steps": "1000", "saturated_steps": "100"})
    assert m["max_error"] == pytest.approx(0.005)
    assert m["rms_error"] == pytest.approx(0.005)
    assert m["max_error_x"] == pytest.approx(0.003) and m["max_error_y"] == pytest.approx(0.004)
    n_before = int(np.sum(t < 5.0))
    assert m["rms_error_all"] == pytest.approx(
        math.sqrt((n_before * 1.0 + (len(t) - n_before) * 0.005 ** 2) / len(t)))
    assert m["effort_thrust"] == pytest.approx(2.0, abs=1e-6)
    assert m["effort_torque"] == pytest.approx(0.5)
    assert m["max_tilt_deg"] == pytest.approx(20.0)
    assert m["saturated_fraction"] == pytest.approx(0.1)
    late = C.episode_metrics(table(t, err), {"outcome": "finished"}, transient=8.0)
    assert late["max_error"] == pytest.approx(0.005)
    assert C.error_window("step") == C.TRANSIENT + C.TRAJECTORIES["step"]["step_time"]


def test_the_table_gives_the_spread_over_seeds_and_counts_every_outcome():
    res = {f"se3+se3/helix/nominal/{s}": {"outcome": "finished", "max_error": 0.001 * s,
                                          "rms_error": 0.0, "rms_error_all": 0.0,
                                          "max_tilt_deg": 30.0, "effort_thrust": 1.0,
                                          "effort_torque": 0.1, "saturated_fraction": 0.0}
           for s in range(1, 6)}
    res["se3+se3/helix/nominal/6"] = {"outcome": "tumbled", "max_error": 99.0}
    rows = C.aggregate(res)
    assert len(rows) == 1
    r = rows[0]
    assert r["seeds"] == 6 and r["outcomes"] == {"finished": 5, "tumbled": 1}
    assert r["max_error"]["median"] == pytest.approx(0.003)
    assert (r["max_error"]["min"], r["max_error"]["max"]) == (0.001, 0.005)
    md = C.markdown(rows, {"seeds": 6, "duration": 20.0})
    assert "| se3+se3 | helix | nominal | 3.00 [1.00, 5.00] |" in md
    assert "finished 5, tumbled 1" in md
    # the same results in another order: the same bytes
    again = C.aggregate(dict(reversed(list(res.items()))))
    assert C.dumps(again) == C.dumps(rows)


def test_a_gene_vector_is_the_loops_declared_gains():
    space = GeneSpace.of("backstepping", "mpc", "both", config="tuned")
    names = space.names()
    assert names[:6] == [f"backstepping.k{i}" for i in range(1, 7)]
    assert names[6:] == ["mpc.q[0,1]", "mpc.q[2]", "mpc.q_rate[0,1]", "mpc.q_rate[2]"]
    v = space.values([1, 2, 3, 4, 5, 6, 7e4, 8e4, 90.0, 100.0])
    assert v["backstepping"] == {f"k{i}": float(i) for i in range(1, 7)}
    assert v["mpc"] == {"q": [7e4, 7e4, 8e4], "q_rate": [90.0, 90.0, 100.0]}
    # the declared search ranges lie inside the parameters' declared ranges
    from quad_core.contract import LOOPS
    from quad_core.params import declared
    for lp in LOOPS:
        params = {p.name: p for p in declared(lp.params)}
        for g in lp.tuning:
            p = params[g.param]
            assert 0.0 <= g.low < g.high, (lp.name, g)
            if p.low is not None:
                assert p.low <= g.low and g.high <= p.high, (lp.name, g)


def test_per_axis_tuning_groups_the_gains_by_the_axis_they_act_on():
    assert GeneSpace.of("backstepping", "mpc", "position", None).axes() == \
        {"z": [0, 1], "x": [2, 3], "y": [4, 5]}
    assert GeneSpace.of("se3", "mpc", "position", None).axes() == \
        {"x": [0, 3], "y": [1, 4], "z": [2, 5]}
    assert GeneSpace.of("se3", "se3", "attitude", None).axes() is None


def test_the_written_gains_file_goes_to_the_nodes_it_names(tmp_path):
    from quad_bringup.graph import gains_files
    space = GeneSpace.of("se3", "se3", "both", config="tuned")
    path = tmp_path / "gains.yaml"
    space.write(path, [float(i + 1) for i in range(len(space))])
    data = yaml.safe_load(path.read_text())
    assert set(data) == {"/**/se3_position", "/**/se3_attitude"}
    assert data["/**/se3_position"]["ros__parameters"]["kx_x"] == 1.0
    assert gains_files(str(path), "se3_position") == [str(path)]
    assert gains_files(str(path), "se3_attitude") == [str(path)]
    assert gains_files(str(path), "mpc") == []


def test_a_finished_flight_without_finite_metrics_is_not_reported_finished():
    t = np.arange(0, 101) * 0.01                       # 1 s: ends before the error window
    m = C.episode_metrics(table(t, np.zeros((len(t), 3))),
                          {"outcome": "finished", "steps": "100"})
    assert m["outcome"] == C.NO_METRICS
    assert "max_error" in m["reason"] and f"t = {C.TRANSIENT:g} s" in m["reason"]
    short = C.episode_metrics(table(t[:1], np.zeros((1, 3))), {"outcome": "finished"})
    assert short["outcome"] == C.NO_METRICS
    diverged = C.episode_metrics(table(t, np.zeros((len(t), 3))), {"outcome": "diverged"})
    assert diverged["outcome"] == "diverged"          # named by the plant: kept
    rows = C.aggregate({"se3+se3/helix/nominal/1": m})
    assert rows[0]["outcomes"] == {C.NO_METRICS: 1} and rows[0]["max_error"]["median"] is None
    text = C.dumps({"episodes": {"a": m}, "rows": rows})
    assert "NaN" not in text and "Infinity" not in text
    import json
    assert json.loads(text)["episodes"]["a"]["max_error"] is None

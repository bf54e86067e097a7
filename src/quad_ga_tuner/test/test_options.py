"""The coordinators' shared settings checks (ROS-free)."""
from __future__ import annotations

import os

import pytest

from quad_ga_tuner import campaign as C
from quad_ga_tuner import options as opt
from quad_ga_tuner.tuner_node import PARAMS


def test_a_campaign_episode_must_outlast_the_start_of_every_metric_window():
    for traj in C.TRAJECTORIES:
        w = C.error_window(traj)
        with pytest.raises(opt.OptionError, match=f"taken from t = {w:g} s on"):
            opt.campaign_duration(w, [traj])
        assert opt.campaign_duration(w + 0.5, [traj]) == w + 0.5
    longest = max(C.TRAJECTORIES, key=C.error_window)
    with pytest.raises(opt.OptionError, match=longest):
        opt.campaign_duration(C.TRANSIENT + 0.5, list(C.TRAJECTORIES))
    for bad in (float("nan"), "x", opt.EPISODE_DURATION[1] + 1):
        with pytest.raises(opt.OptionError):
            opt.campaign_duration(bad, ["helix"])


def test_workers_timeouts_and_attach_lists():
    assert opt.workers(opt.MAX_WORKERS, []) == opt.MAX_WORKERS
    for n, attach in ((opt.MAX_WORKERS + 1, []), (-1, [3]), (0, []), (True, [])):
        with pytest.raises(opt.OptionError):
            opt.workers(n, attach)
    assert opt.workers(0, [3]) == 0
    assert opt.attach_list("191") == [191] and opt.attach_list(" 4, 5 ,") == [4, 5]
    assert opt.attach_list(191) == [191] and opt.attach_list("") == []
    for bad, why in (("4,x", "'x' is not"), ("233", "'233' is not"), ("4,4", "twice"),
                     ("-1", "'-1' is not")):
        with pytest.raises(opt.OptionError, match=why):
            opt.attach_list(bad)
    assert opt.episode_timeout(opt.EPISODE_TIMEOUT[0]) == opt.EPISODE_TIMEOUT[0]
    with pytest.raises(opt.OptionError, match="episode_timeout 0 s"):
        opt.episode_timeout(0)
    with pytest.raises(opt.OptionError, match="--domain-id"):
        opt.domain_id(999)


def test_the_estimator_is_one_of_the_contracts_and_flies_on_graphs_that_start_it():
    from quad_core.contract import ESTIMATORS
    ekf = ESTIMATORS[0]
    assert opt.estimator(ekf) == ekf and opt.estimator(" ") == "" and opt.estimator(None) == ""
    with pytest.raises(opt.OptionError, match="--estimator 'ukf': one of ekf"):
        opt.estimator("ukf", "--estimator")
    opt.estimator_graphs(ekf, 1, "")
    opt.estimator_graphs(ekf, 0, "tcp://10.0.0.1:8786")
    opt.estimator_graphs("", 0, "")
    opt.estimator_graphs(ekf, 0, "", ["", ekf])         # an attached graph has it
    for attached in ((), [""]):
        with pytest.raises(opt.OptionError, match="--workers 0: episodes on the estimator "
                                                  "ekf fly on spawned graphs or on attached "
                                                  "ones started with it"):
            opt.estimator_graphs(ekf, 0, "", attached, "--workers")
    assert {x.name: x for x in PARAMS}["estimator"].default == ""


def test_a_worker_graph_on_the_estimator_is_the_graph_the_coordinators_spawn():
    """worker_graph --estimator ekf: the estimator node, the plant's sensors on, and the
    estimator given the plant's schedule, as quad_ga_tuner.episodes.Worker spawns it."""
    from quad_bringup.preflight import estimator_overrides
    from quad_core.contract import ESTIMATOR, ESTIMATORS, PLANT
    from quad_ga_tuner.episodes import EPISODE_PLANT
    from quad_ga_tuner.worker_graph import graph_of
    nodes, params = graph_of("se3", "pid", ESTIMATORS[0], "tuned")
    assert [n for _, _, n in nodes][-1] == ESTIMATOR
    assert ("quad_estimator", "estimator", ESTIMATOR) in nodes
    assert params[PLANT] == {**EPISODE_PLANT, "sensors": "true"}
    assert params[ESTIMATOR] == estimator_overrides("tuned", {})
    assert set(params[ESTIMATOR]) == {"control_period", "pose_period", "pose_latency"}
    plain, params = graph_of("se3", "pid", "", "tuned")
    assert plain == nodes[:-1] and params == {PLANT: EPISODE_PLANT}


def test_worker_graph_refuses_an_estimator_with_the_options_reason(capsys):
    from quad_ga_tuner.worker_graph import main
    assert main(["--domain-id", "5", "--estimator", "ukf"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "worker_graph: --estimator 'ukf': one of ekf, or empty for none"


def test_an_attached_graph_flies_the_episodes_of_its_pair_and_estimator_only():
    from types import SimpleNamespace
    from quad_ga_tuner.engine import Engine
    eng = SimpleNamespace(spawned=[0], attach={1: 40, 2: 41, 3: 42})
    attached = {40: ("se3", "pid", ""), 41: ("se3", "pid", "ekf"), 42: ("pid", "pid", "ekf")}
    assert Engine.where(eng, ("se3", "pid"), attached, "") == [0, 1]
    assert Engine.where(eng, ("se3", "pid"), attached, "ekf") == [0, 2]
    assert Engine.where(eng, ("pid", "pid"), attached, "") == [0]
    assert Engine.where(SimpleNamespace(spawned=[0], attach={}), ("se3", "pid"), {}, "ekf") \
        is None


def test_the_tuner_declares_the_shared_ranges():
    p = {x.name: x for x in PARAMS}
    assert (p["workers"].low, p["workers"].high) == (0, opt.MAX_WORKERS)
    assert (p["episode_duration"].low, p["episode_duration"].high) == opt.EPISODE_DURATION
    assert (p["episode_timeout"].low, p["episode_timeout"].high) == opt.EPISODE_TIMEOUT


def test_an_output_folder_is_checked_without_making_anything(tmp_path):
    assert opt.output_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "file").write_text("")
    with pytest.raises(opt.OptionError, match="is not a folder"):
        opt.output_dir(tmp_path / "file" / "x")
    with pytest.raises(opt.OptionError, match="/dev/null is not a folder"):
        opt.output_dir("/dev/null/x")
    with pytest.raises(opt.OptionError, match="empty"):
        opt.output_dir("")
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(opt.OptionError, match="permission denied"):
            opt.output_dir(ro / "x")


def test_the_environment_check_is_quad_cores():
    opt.environment({"HOME": "/tmp"})
    with pytest.raises(opt.OptionError, match="environment: HOME is not set"):
        opt.environment({})


def test_a_campaigns_loop_parameters_are_checked_as_fly_checks_them(capsys):
    """compare --set NODE.PARAM=VALUE: typed by the node's declared parameter, given only
    to the pairs with that node; a node of no pair, the plant, a wrong type, an unknown
    parameter or a GA budget beside it are one line and exit 2."""
    from quad_ga_tuner.compare import loop_overrides, options
    got = loop_overrides(["backstepping.disturbance_observer=true", "se3_position.mass=2"],
                         [("backstepping", "mpc"), ("se3", "se3"), ("pid", "pid")], "tuned")
    assert got == {"backstepping+mpc": {"backstepping": {"disturbance_observer": True}},
                   "se3+se3": {"se3_position": {"mass": 2.0}}, "pid+pid": {}}
    assert options(["--set", "backstepping.k1=20"]).overrides["backstepping+mpc"] == \
        {"backstepping": {"k1": 20.0}}
    for bad, why in ((["--set", "plant.mass_scale=2"], "no node 'plant'"),
                     (["--set", "backstepping.k1=fast"], "k1"),
                     (["--set", "backstepping.nope=1"], "has no parameter 'nope'"),
                     (["--pairs", "se3+se3", "--set", "backstepping.k1=2"], "no node"),
                     (["--set", "backstepping.k1=2", "--tune-episodes", "4"], "not to the GA")):
        with pytest.raises(SystemExit) as e:
            options(bad)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert why in err and len(err.strip().splitlines()) == 1, err

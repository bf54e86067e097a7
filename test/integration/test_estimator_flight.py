"""The estimator in the loop over the graph (./quad fly --estimator ekf): the plant's IMU
and motion capture, fused by quad_estimator's node, fly the helix; the record holds every
step of every lockstep topic including imu; two flights at once fly identically; the
figure of the estimate against the truth; under two CPU hogs, in separate processes and
composed, the record stays complete and the flight the unloaded one."""
from __future__ import annotations

import pytest

from flights import cpu_hogs, fly, fly_at_once, fly_with_intruder
from quad_core.contract import ESTIMATOR, STEPPED, publishers
from quad_sim.sensors import PRIMEX13

HOGGED = ("--duration", "15", "--estimator", "ekf", "--no-plots")


def test_helix_on_the_estimator_finishes_with_a_complete_record_and_small_errors(tmp_path):
    runs = fly_at_once(tmp_path, ["a", "b"], "--duration", "15", "--estimator", "ekf")
    (pa, run_a, s), (pb, run_b, sb) = runs["a"], runs["b"]
    for p, summary in ((pa, s), (pb, sb)):
        assert p.returncode == 0, p.stderr
        assert summary["exit_status"] == "finished", summary["message"]
    assert set(s["node_exit_codes"]) >= {"quad_estimator/estimator"}
    assert set(s["node_exit_codes"].values()) == {0}
    rec = s["record"]
    assert rec["complete"], rec["problem"]
    assert rec["mcap_stamps"]["/imu"] == s["samples"] == 1501
    assert rec["mcap_stamps"]["/state"] == rec["mcap_stamps"]["/ground_truth"] == 1501
    assert rec["mcap_stamps"]["/pose"] == 751                 # a frame every 2 steps
    # Lockstep: the same seed gives the same flight, whatever the load of the other one.
    assert (run_a / "flight.csv").read_bytes() == (run_b / "flight.csv").read_bytes()
    # Tracking on the estimate: the 1 cm (nominal); measured 0.4 mm.
    for ax in "xyz":
        assert s[f"max_abs_err_{ax}"] <= 0.01, (ax, s[f"max_abs_err_{ax}"])
    # Estimation error against ground_truth, from the pose's noise (0.2 mm, 1 mrad per
    # frame): the filter stays within 5 of them.
    for ax in "xyz":
        assert s[f"estimation_max_abs_err_{ax}"] <= 5.0 * PRIMEX13.position_noise
    for ax in ("roll", "pitch", "yaw"):
        assert s[f"estimation_max_abs_err_{ax}"] <= 5.0 * PRIMEX13.attitude_noise
    print({k: f"{v:.3g}" for k, v in s.items() if k.startswith("estimation_")})
    # The estimate against the truth with its +-3 sigma band, from the recording.
    assert (run_a / "fig8_estimation.png").stat().st_size > 10_000


@pytest.fixture(scope="module")
def unloaded_on_the_estimator(tmp_path_factory):
    """The reference: the 15 s helix on the estimator with nothing else to do."""
    tmp = tmp_path_factory.mktemp("unloaded")
    p, run, s = fly(tmp, "unloaded", *HOGGED)
    assert p.returncode == 0, p.stderr
    assert s["exit_status"] == "finished" and s["record"]["complete"], s["record"]
    return run


@pytest.mark.parametrize("compose", [False, True], ids=["separate", "composed"])
def test_the_record_on_the_estimator_is_complete_under_two_cpu_hogs(
        tmp_path, unloaded_on_the_estimator, compose):
    """Two CPU-bound processes beside a lockstep flight on the estimator (2 cores): every
    step of every lockstep topic of that graph, the estimator's state among them, is in
    flight.mcap, and the flight is the unloaded one, byte for byte."""
    with cpu_hogs(2):
        p, run, s = fly(tmp_path, "loaded", *HOGGED, *(["--compose"] if compose else []))
    assert p.returncode == 0, p.stderr[-3000:]
    assert s["exit_status"] == "finished", s["message"]
    assert set(s["node_exit_codes"].values()) == {0}, s["node_exit_codes"]
    rec = s["record"]
    assert rec["complete"], rec["problem"]
    assert rec["rows"] == s["samples"] == 1501 and rec["missing_steps"] == 0
    graph = publishers(estimator="ekf")
    assert graph["state"] == ESTIMATOR
    stepped = {f"/{t}" for t in STEPPED if t in graph} | {"/ground_truth"}
    assert {"/imu", "/state"} <= stepped
    assert set(rec["mcap_stamps"]) == stepped | {"/pose"}, rec["mcap_stamps"]
    assert rec["mcap_stamps"] == {**dict.fromkeys(stepped, 1501), "/pose": 751}
    assert (run / "flight.csv").read_bytes() == \
        (unloaded_on_the_estimator / "flight.csv").read_bytes()


def test_a_foreign_publisher_on_the_sensors_changes_nothing_and_is_reported(
        tmp_path, unloaded_on_the_estimator):
    """A foreign node publishing plausible imu, pose and state for 2 s of a 60 s flight on
    the estimator: the plant holds the flight while it is there, the estimator and the
    recorder take none of its messages, the steps and frames they refused come again, and
    the flight is the unloaded one, byte for byte (its first 15 s: the unloaded flight's)."""
    code, err, run, s = fly_with_intruder(
        tmp_path, "intruded", "--topics", "imu,pose,state", "--listen", "episode_time",
        fly_args=("--duration", "60", "--estimator", "ekf", "--no-plots"))
    assert code == 0, err[-3000:]
    assert s["exit_status"] == "finished", s["message"]
    rec = s["record"]
    assert rec["complete"], rec["problem"]
    seen = rec["foreign_publishers_seen"]
    for topic in ("/imu", "/pose", "/state"):
        assert f"{topic}:" in seen and "/intruder" in seen, seen
    assert s["held_for_foreign_publishers_s"] > 0.5
    assert set(s["mcap_refused_foreign"]) >= {"/imu", "/pose", "/state"}, s
    assert rec["mcap_stamps"]["/pose"] == 3001 and rec["mcap_stamps"]["/imu"] == 6001
    print(s["mcap_refused_foreign"], s["held_for_foreign_publishers_s"])
    unloaded = (unloaded_on_the_estimator / "flight.csv").read_bytes().split(b"\n")
    assert (run / "flight.csv").read_bytes().split(b"\n")[:1502] == unloaded[:1502]

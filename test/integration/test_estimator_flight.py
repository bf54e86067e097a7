"""The estimator in the loop over the graph (./quad fly --estimator ekf): the plant's IMU
and motion capture, fused by quad_estimator's node, fly the helix; the record holds every
step of every lockstep topic including imu; two flights at once fly identically; the
figure of the estimate against the truth."""
from __future__ import annotations

from flights import fly_at_once
from quad_sim.sensors import PRIMEX13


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

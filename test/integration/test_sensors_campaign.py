"""The campaign's ``sensors`` condition: its episodes fly on graphs with the state
estimator (the plant's sensors on), next to the graphs of the other conditions."""
from __future__ import annotations

import json
import math
from pathlib import Path

from quad_core.contract import ESTIMATOR
from quad_ga_tuner import campaign as C
from quad_ga_tuner.compare import logs_of
from test_coordinators import run


def test_a_sensors_episode_flies_on_the_estimator_and_a_nominal_one_without(tmp_path):
    p = run("compare", "--pairs", "se3+se3", "--trajectories", "hover", "--conditions",
            "nominal,sensors", "--seeds", "1", "--duration", "6", "--workers", "1",
            "--no-plots", "--output-dir", str(tmp_path), timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    out = Path(p.stdout.strip())
    episodes = json.loads((out / "episodes.json").read_text())
    sensors, nominal = episodes["se3+se3/hover/sensors/1"], episodes["se3+se3/hover/nominal/1"]
    assert sensors["outcome"] == nominal["outcome"] == "finished", episodes
    assert sensors["steps"] == nominal["steps"] == 600
    # The controllers flew the estimate: it differs from the truth the errors are taken
    # on, by a finite amount on every axis.
    est = [v for k, v in sensors.items() if k.startswith("estimation_max_abs_err_")]
    assert len(est) == 9 and all(math.isfinite(v) and v > 0.0 for v in est), sensors
    assert not any(k.startswith("estimation_") for k in nominal), nominal
    # Each graph's nodes exited cleanly; the estimator is in the sensors' graph only.
    graphs = {}
    for cond in ("nominal", "sensors"):
        folder = logs_of(C.Episode("se3", "se3", "hover", cond, 1))
        status = out / "logs" / folder / "worker0" / "quad_bringup_container.status.json"
        nodes = json.loads(status.read_text())["nodes"]
        assert all(n["code"] == 0 for n in nodes), nodes
        graphs[cond] = {n["node"] for n in nodes}
    assert f"/{ESTIMATOR}" in graphs["sensors"] and f"/{ESTIMATOR}" not in graphs["nominal"]
    table = (out / "comparison.md").read_text()
    assert "| se3+se3 | hover | sensors |" in table and "finished 1 |" in table

"""The campaign's ``sensors`` condition and ``tune --estimator``: their episodes fly on
graphs with the state estimator (the plant's sensors on), next to the graphs of the other
conditions."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from quad_core.contract import ESTIMATOR
from quad_ga_tuner import campaign as C
from quad_ga_tuner.compare import logs_of
from test_coordinators import run


def graph_nodes_of(logs: Path) -> set:
    """The nodes of the graph whose logs are in ``logs``; each exited cleanly."""
    nodes = json.loads((logs / "quad_bringup_container.status.json").read_text())["nodes"]
    assert all(n["code"] == 0 for n in nodes), nodes
    return {n["node"] for n in nodes}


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
    graphs = {cond: graph_nodes_of(out / "logs" / logs_of(C.Episode("se3", "se3", "hover",
                                                                     cond, 1)) / "worker0")
              for cond in ("nominal", "sensors")}
    assert f"/{ESTIMATOR}" in graphs["sensors"] and f"/{ESTIMATOR}" not in graphs["nominal"]
    table = (out / "comparison.md").read_text()
    assert "| se3+se3 | hover | sensors |" in table and "finished 1 |" in table


def test_the_tuner_flies_its_episodes_on_the_estimator(tmp_path):
    p = run("tuner", "--estimator", C.estimator("sensors"), "--episodes", "2",
            "--population", "4", "--batch", "2", "--episode-duration", "2.0", "--workers",
            "1", "--output-dir", str(tmp_path), timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    out = Path(p.stdout.strip()).parent
    with open(out / "history.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and all(r["status"] == "finished" and math.isfinite(float(r["total"]))
                                  for r in rows), rows
    assert f"/{ESTIMATOR}" in graph_nodes_of(out / "logs" / "worker0")

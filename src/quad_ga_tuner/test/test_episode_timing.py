"""Where an engine run's time goes (quad_ga_tuner.episode_task.timing, engine.breakdown):
the bookkeeping behind timing.json's ``breakdown``, without ROS."""
import math

import pytest

from quad_ga_tuner.engine import breakdown
from quad_ga_tuner.episode_task import timing


def test_a_task_s_time_is_its_phases_and_the_rest():
    t = timing({"connect_s": 0.5, "setup_s": 0.1, "flight_s": 2.0, "record_s": 0.1,
                "table_s": 0.05, "score_s": 0.05, "graph_cpu_s": 1.5, "worker_cpu_s": 0.4},
               started_s=1.0, wall_s=4.0)
    assert t["graph_start_s"] == 1.5 and t["connect_s"] == 0.0    # its topics matched
    assert t["wall_s"] == 4.0
    assert t["other_s"] == pytest.approx(0.2)      # CPU figures are not phases
    assert t["graph_cpu_s"] == 1.5


def test_on_a_reused_graph_the_wait_for_its_topics_is_the_episode_s():
    t = timing({"connect_s": 0.25, "flight_s": 1.0}, started_s=0.0, wall_s=1.25)
    assert t["graph_start_s"] == 0.0 and t["connect_s"] == 0.25 and t["other_s"] == 0.0


def test_a_task_that_took_less_than_its_phases_leaves_no_negative_rest():
    assert timing({"flight_s": 2.0}, 0.0, 1.9)["other_s"] == 0.0


def episode(start=0.0, graph_cpu=1.0, **kw):
    return timing({"connect_s": 0.0, "setup_s": 0.1, "flight_s": 1.0, "record_s": 0.0,
                   "table_s": 0.0, "score_s": 0.0, "graph_cpu_s": graph_cpu,
                   "worker_cpu_s": 0.5, **kw}, start, start + 1.1)


def test_the_breakdown_averages_phases_and_cpu_and_counts_graph_starts():
    runs = [episode(2.0, graph_start_cpu_s=0.8), episode(), episode(), episode()]
    b = breakdown(runs, wall_s=4.0 + 2.0, workers=1, coordinator_cpu_s=0.4)
    assert b["episodes"] == 4 and b["graph_starts"] == 1
    assert b["graph_start_s"] == 2.0 and b["graph_start_cpu_s"] == 0.8
    assert b["mean_s"]["flight_s"] == pytest.approx(1.0)
    assert b["mean_s"]["wall_s"] == pytest.approx((3.1 + 3 * 1.1) / 4)
    assert "graph_start_s" not in b["mean_s"] and "graph_cpu_s" not in b["mean_s"]
    assert b["cpu_per_episode_s"] == {"graph": 1.0, "engine_worker": 0.5,
                                      "coordinator": 0.1}
    assert b["busy_share"] == pytest.approx((3.1 + 3 * 1.1) / 6.0)


def test_an_attached_graph_s_cpu_is_unknown_and_left_out():
    b = breakdown([episode(graph_cpu=math.nan), episode(graph_cpu=2.0)], 2.2, 2, 0.0)
    assert b["cpu_per_episode_s"]["graph"] == 2.0
    assert b["busy_share"] == pytest.approx(2.2 / 4.4)
    assert breakdown([episode(graph_cpu=math.nan)], 1.1, 1, 0.0)[
        "cpu_per_episode_s"]["graph"] is None


def test_no_episode_no_breakdown():
    assert breakdown([], 1.0, 1, 0.0) == {"episodes": 0}

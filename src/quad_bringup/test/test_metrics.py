"""Flight metrics: a flight that ran its course is told apart from one that tracked."""
from __future__ import annotations

import numpy as np

from quad_bringup.metrics import COLUMNS, FAR_OFF_M, IDX, summarize


def table(offset_at_end: float, n: int = 1001) -> np.ndarray:
    d = np.zeros((n, len(COLUMNS)))
    d[:, IDX["t"]] = np.arange(n) * 0.01
    d[:, IDX["z_ref"]] = 1.0
    d[:, IDX["z"]] = 1.0 + np.linspace(0.0, offset_at_end, n)
    return d


def test_a_flight_that_ends_on_the_reference_is_tracking():
    s = summarize(table(0.001))
    assert not s["far_off"] and abs(s["final_position_error_m"] - 0.001) < 1e-12


def test_a_flight_that_ends_far_from_the_reference_is_far_off():
    s = summarize(table(15.8))
    assert s["far_off"] and abs(s["final_position_error_m"] - 15.8) < 1e-9
    assert not summarize(table(FAR_OFF_M))["far_off"]


def test_a_non_finite_end_is_far_off():
    d = table(0.0)
    d[-1, IDX["x"]] = np.nan
    assert summarize(d)["far_off"]


def test_a_flight_that_ends_inside_its_transient_is_not_judged():
    """A 1 s flight is still converging on the reference: the far-off judgement, like the
    error metrics, starts after the transient."""
    s = summarize(table(15.8, n=101))
    assert not s["far_off"] and abs(s["final_position_error_m"] - 15.8) < 1e-9
    assert summarize(table(15.8, n=101), transient=0.5)["far_off"]

"""An episode's recorder takes only the topics its scorer reads (fitness.RECORDED for the
tuner, campaign.RECORDED for a campaign): a table of those alone must score, and give the
metrics, exactly as the whole table does, and be complete on them."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_bringup.flight_table import KEYS, FlightTable
from quad_core import contract as C
from quad_core import wire as W
from quad_core.types import Reference, VehicleState
from quad_ga_tuner import campaign, fitness
from quad_ga_tuner.episode_task import Job, recorded_keys

START = 3_000_000_000
PERIOD = 10_000_000
STEPS = 1201                   # 12 s: past the campaign's 5 s transient


def messages(k: int) -> dict:
    """Topic -> serialized message of step k: a tilted vehicle off a helix, every
    command and rotor speed varying, so that any column a scorer reads matters."""
    t = k * PERIOD * 1e-9
    ns = START + k * PERIOD
    roll, pitch = 0.2 * math.sin(t), 0.1 * math.cos(2 * t)
    q = (math.cos(roll / 2) * math.cos(pitch / 2), math.sin(roll / 2) * math.cos(pitch / 2),
         math.cos(roll / 2) * math.sin(pitch / 2), -math.sin(roll / 2) * math.sin(pitch / 2))
    st = VehicleState(t, (math.cos(t) + 0.1 * math.sin(3 * t), math.sin(t), 0.5 * t),
                      (-math.sin(t), math.cos(t), 0.5), q, (0.1, -0.2, 0.05))
    ref = Reference(t, (math.cos(t), math.sin(t), 0.5 * t + 0.02),
                    (-math.sin(t), math.cos(t), 0.5), (0.0, 0.0, 0.0), 0.3)
    return {
        "state": W.encode_state(ns, st),
        "reference": W.encode_reference(*divmod(ns, 1_000_000_000), ref),
        "attitude_setpoint": W.encode_attitude(ns, roll, pitch, 0.3),
        "thrust": W.encode_wrench(ns, force=(0.0, 0.0, 17.0 + math.sin(5 * t))),
        "torque": W.encode_wrench(ns, torque=(0.01 * math.sin(t), 0.02, -0.01 * t)),
        "rotor_speeds": W.encode_rotors(ns, (400.0 + t, 410.0, 420.0, 430.0), (0.0,) * 4),
        "episode_time": W.encode_time_reference(ns, START, "episode 1"),
    }


def flown(keys=None) -> FlightTable:
    """The table a recorder of ``keys`` (None: all) files from the episode: only the
    topics of those keys reach it (FlightRecorder subscribes to nothing else)."""
    ft = FlightTable(keys)
    topics = [t for t in C.TABLE if keys is None or C.TABLE[t] in (*keys, "episode")]
    for k in range(STEPS):
        m = messages(k)
        for topic in topics:
            if topic in m:
                assert ft.handler(topic)(m[topic]) is True
    return ft


@pytest.mark.parametrize("kind", ["tuning", "campaign"])
def test_the_recorded_keys_score_as_the_whole_table(kind):
    job = Job("backstepping", "mpc", gains=(1.0,) if kind == "tuning" else None)
    keys = recorded_keys(job)
    assert keys == (fitness.RECORDED if kind == "tuning" else campaign.RECORDED)
    whole, part = flown(), flown(keys)
    end = START + (STEPS - 1) * PERIOD
    assert part.complete(end) and part.missing(START, end, PERIOD) == {}
    a, b = whole.table(), part.table()
    assert a.shape == b.shape and np.isnan(b).any()      # the columns not recorded
    if kind == "tuning":
        sa, sb = (fitness.score(x, "finished", 12.0, 3) for x in (a, b))
        assert sa == sb and sa["status"] == "finished" and sa["total"] > 0.0
    else:
        status = {"outcome": "finished", "steps": str(STEPS - 1), "saturated_steps": "3"}
        ma, mb = (campaign.episode_metrics(x, status) for x in (a, b))
        assert ma == mb and ma["outcome"] == "finished" and ma["effort_torque"] > 0.0


def test_a_table_of_some_keys_is_complete_on_them_and_refuses_unknown_ones():
    part = FlightTable(("state", "ref"))
    assert part.lockstep_keys == ("state", "ref")
    whole = FlightTable()
    assert set(whole.lockstep_keys) == set(KEYS) - {"truth"}
    m = messages(0)
    for ft in (part, whole):
        for topic in ("state", "reference", "episode_time"):
            ft.handler(topic)(m[topic])
    assert part.complete(START) and not whole.complete(START)
    assert set(whole.missing(START, START, PERIOD)) == {"sp", "thrust", "torque", "rotors"}
    with pytest.raises(ValueError, match="no table key wheels"):
        FlightTable(("state", "wheels"))

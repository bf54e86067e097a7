"""quad_core.contract.TOPICS is the only topic table: the lists the nodes use (the plant's
foreign-publisher watch, the record's lockstep and guarded sets, the flight table's names)
are derived from its fields, and a package outside quad_core adds a lockstep participant
with an entry point of the group quad_core.participants. ROS-free."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib.metadata import EntryPoint

import pytest

from quad_core import contract as C

DECLARATION = '''
from quad_core.contract import WORLD_FRAME, Topic
ONE = Topic("{name}", "nav_msgs/msg/Odometry", "{node}", WORLD_FRAME, stepped=True)
SEVERAL = (Topic("{name}_a", "std_msgs/msg/String", "{node}", sim_time=False),
           Topic("{name}_b", "nav_msgs/msg/Odometry", "{node}", WORLD_FRAME, stepped=True))
CLASH = Topic("state", "nav_msgs/msg/Odometry", "{node}", WORLD_FRAME, stepped=True)
ABSOLUTE = Topic("/{name}", "nav_msgs/msg/Odometry", "{node}", stepped=True)
WITH_TABLE = Topic("{name}", "nav_msgs/msg/Odometry", "{node}", stepped=True, table="state")
NOT_A_TOPIC = ("{name}",)
'''


@pytest.fixture
def declared(tmp_path, monkeypatch):
    """A module ``declared_topics`` on sys.path holding the declarations above."""
    (tmp_path / "declared_topics.py").write_text(DECLARATION.format(name="relayed",
                                                                    node="relay"))
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("declared_topics", None)
    yield lambda name, attr: EntryPoint(name, f"declared_topics:{attr}", C.PARTICIPANTS_GROUP)
    sys.modules.pop("declared_topics", None)


def test_the_derived_lists_are_the_graphs_own_topics():
    stepped = ("clock", "episode_time", "state", "rotor_speeds", "reference",
               "attitude_setpoint", "thrust", "torque")
    # imu, pose: the plant's with its sensors on (a graph with the estimator,
    # docs/estimator.md); pose is framed: every pose_period, stamped pose_latency early
    assert C.STEPPED == stepped + ("imu",)
    assert C.LOCKSTEP == stepped + ("status", "imu", "pose")
    assert C.GUARDED == stepped + ("status", "ground_truth", "imu", "pose")
    assert C.WATCHED == ("/clock",) + stepped[1:] + ("imu", "pose")
    assert C.FRAMED == {"pose": ("pose_period", "pose_latency")}
    assert C.frame_grids({"pose_period": 0.02, "pose_latency": 0.03}) == \
        {"pose": (20_000_000, -30_000_000)}
    assert set(C.publishers()) == {t.name for t in C.TOPICS} - {"imu", "pose"}
    assert set(C.publishers(estimator="ekf")) == {t.name for t in C.TOPICS}
    assert C.publishers(estimator="ekf")["state"] == C.ESTIMATOR
    assert C.TABLE == {"episode_time": "episode", "state": "state", "rotor_speeds": "rotors",
                       "reference": "ref", "attitude_setpoint": "sp", "thrust": "thrust",
                       "torque": "torque", "ground_truth": "truth"}
    assert C.TOPICS == C.GRAPH_TOPICS            # no participant installed here


def test_a_stepped_topic_is_in_the_lockstep_set_guarded_and_watched_unless_it_says_not():
    t = C.Topic("x", "std_msgs/msg/String", "n", stepped=True)
    assert (t.lockstep, t.guarded, t.watched, t.published_as) == (True, True, True, "x")
    t = C.Topic("x", "std_msgs/msg/String", "n")
    assert (t.lockstep, t.guarded, t.watched) == (False, False, False)
    t = C.Topic("x", "std_msgs/msg/String", "n", lockstep=True)
    assert (t.lockstep, t.guarded, t.watched) == (True, True, False)
    t = C.Topic("x", "std_msgs/msg/String", "n", stepped=True, watched=False, guarded=False,
                node_name="/x")
    assert (t.lockstep, t.guarded, t.watched, t.published_as) == (True, False, False, "/x")


def test_participants_come_in_the_order_of_their_entry_points_names(declared):
    got = C.participant_topics([declared("b", "SEVERAL"), declared("a", "ONE")])
    assert [t.name for t in got] == ["relayed", "relayed_a", "relayed_b"]
    table = C.GRAPH_TOPICS + got
    assert C.names(table, "stepped") == C.STEPPED + ("relayed", "relayed_b")
    assert C.names(table, "lockstep") == C.LOCKSTEP + ("relayed", "relayed_b")
    assert C.names(table, "watched") == C.names(C.GRAPH_TOPICS, "watched") + (
        "relayed", "relayed_b")


@pytest.mark.parametrize("attr, why", [
    ("CLASH", "'state' is already declared by the graph"),
    ("ABSOLUTE", "needs a relative name"),
    ("WITH_TABLE", "the flight table's columns are the graph's own"),
    ("NOT_A_TOPIC", "is not a quad_core.contract.Topic"),
    ("MISSING", "does not load"),
])
def test_a_declaration_that_does_not_fit_is_refused_naming_its_entry_point(declared, attr,
                                                                           why):
    with pytest.raises(C.ParticipantError) as e:
        C.participant_topics([declared("broken", attr)])
    assert why in str(e.value) and "participant 'broken'" in str(e.value), str(e.value)


def test_two_participants_may_not_declare_the_same_topic(declared):
    with pytest.raises(C.ParticipantError, match="already declared by participant 'a'"):
        C.participant_topics([declared("a", "ONE"), declared("b", "ONE")])


def _installed(tmp_path, attr: str, code: str) -> subprocess.CompletedProcess:
    """``code`` run by a fresh interpreter with a participant installed as pip (or colcon,
    from a setup.py with entry_points) installs one: a dist-info folder with
    entry_points.txt on PYTHONPATH, naming ``declared_topics:<attr>``."""
    (tmp_path / "declared_topics.py").write_text(DECLARATION.format(name="relayed",
                                                                    node="relay"))
    info = tmp_path / "declared_participant-0.1.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: declared-participant\n"
                                   "Version: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{C.PARTICIPANTS_GROUP}]\n"
                                           f"relay = declared_topics:{attr}\n")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(tmp_path), env.get("PYTHONPATH"))
                                        if p)
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=60, check=False)


def test_an_installed_entry_point_adds_its_topics_to_every_derived_list(tmp_path):
    """A fresh interpreter's contract has the installed participant's topic in every
    list, published by its own node."""
    code = ("import json; from quad_core import contract as C; print(json.dumps("
            "[C.STEPPED, C.LOCKSTEP, C.GUARDED, C.WATCHED, C.publishers()]))")
    p = _installed(tmp_path, "ONE", code)
    assert p.returncode == 0, p.stderr
    stepped, lockstep, guarded, watched, publishers = json.loads(p.stdout)
    assert stepped == [*C.STEPPED, "relayed"]
    assert lockstep == [*C.LOCKSTEP, "relayed"]
    assert guarded == [*C.GUARDED, "relayed"]
    assert watched == [*C.WATCHED, "relayed"]
    assert publishers == {**C.publishers(), "relayed": "relay"}


def test_an_installed_declaration_that_does_not_fit_ends_the_import_in_one_line(tmp_path):
    p = _installed(tmp_path, "CLASH", "import quad_core.contract")
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "participant 'relay'" in p.stderr and "'state' is already declared" in p.stderr

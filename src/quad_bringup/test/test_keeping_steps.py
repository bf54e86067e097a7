"""Keeping every step (quad_bringup.steps.StepKeeper) and noticing a silent plant
(quad_bringup.supervision.PlantWatch), fed stamps and times directly: no DDS."""
from __future__ import annotations

from quad_bringup.flight_table import LOCKSTEP_KEYS, FlightTable
from quad_bringup.steps import StepKeeper
from quad_bringup.supervision import Patience, PlantWatch
from quad_core import wire as W
from quad_core.types import VehicleState

P = 10_000_000          # ns, one step
T0 = 5 * P              # the episode's start


def _keeper(**kw):
    k = StepKeeper(P, ("a", "b", "gt"), optional=("gt",), **kw)
    for t in ("a", "b", "gt"):
        k.track(t)
    return k


def test_settled_is_the_last_step_every_topic_holds_from_the_start():
    k = _keeper()
    k.file("a", T0)                      # before the start is known: kept above
    assert k.settled_ns() == -1
    k.start(T0)
    assert k.settled_ns() == T0 - P      # b has nothing yet
    for s in range(T0, T0 + 4 * P, P):
        k.file("b", s)
    k.file("a", T0 + P)
    assert k.settled_ns() == T0 + P      # a: 0, 1; b: 0..3
    k.file("a", T0 + 3 * P)              # a hole at step 2
    assert k.settled_ns() == T0 + P and not k.has("a", T0 + 2 * P)
    k.file("a", T0 + 2 * P)              # the replay fills it
    assert k.settled_ns() == T0 + 3 * P
    assert k.counts() == {"a": 4, "b": 4}   # gt: nothing filed, not counted


def test_a_framed_topic_is_kept_on_its_own_grid_and_held_up_to_its_next_frame():
    """A pose every 3 steps, stamped 2 steps before the step it comes with: the frame of
    the step T0 + 3k P is stamped T0 + (3k - 2) P, and holding it holds the topic up to
    the step before the next frame."""
    k = StepKeeper(P, ("a", "pose"), grids={"pose": (3 * P, -2 * P)})
    for t in ("a", "pose"):
        k.track(t)
    k.start(T0)
    for s in range(T0, T0 + 10 * P, P):
        k.file("a", s)
    assert k.settled_ns() == T0 - P                  # no frame yet, not even the first
    k.file("pose", T0 - 2 * P)                       # frame 0, with step 0
    assert k.settled_ns() == T0 + 2 * P              # frame 1 comes with step 3
    k.file("pose", T0 + 4 * P)                       # frame 2 (step 6): frame 1 is lost
    assert k.settled_ns() == T0 + 2 * P and not k.has("pose", T0 + P)
    asked = []
    k.repair(0.0, lambda *a: asked.append(a))
    assert asked == [("pose", T0 + P, T0 + 4 * P)]   # in the topic's own stamps
    k.file("pose", T0 + P)                           # the replay
    assert k.settled_ns() == T0 + 8 * P              # frames 0..2: up to step 8
    assert not k.complete(T0 + 9 * P)                # frame 3 comes with step 9
    asked.clear()
    k.repair(1.0, lambda *a: asked.append(a))
    assert asked == [("pose", T0 + 7 * P, T0 + 7 * P)]
    k.file("pose", T0 + 7 * P)
    assert k.complete(T0 + 9 * P)
    assert k.counts() == {"a": 10, "pose": 4}


def test_an_untracked_topic_is_not_waited_for_and_the_optional_one_neither():
    k = StepKeeper(P, ("a", "b", "gt"), optional=("gt",))
    k.track("a")
    k.start(T0)
    k.file("a", T0)
    assert k.settled_ns() == T0           # b has no channel: not waited for
    k.track("gt")
    assert k.settled_ns() == T0           # optional
    k.file("unknown", T0)                 # a topic it does not keep: ignored


def test_repair_asks_for_each_hole_at_most_every_ask_every_and_not_while_foreign():
    k = _keeper(ask_every=0.25)
    k.start(T0)
    for s in (T0, T0 + 3 * P):
        k.file("a", s)
        k.file("b", s)
    asked = []
    ask = lambda t, lo, hi: asked.append((t, lo, hi))       # noqa: E731
    k.repair(10.0, ask, may_ask=lambda t: t != "b")
    assert asked == [("a", T0 + P, T0 + 3 * P)]             # b: a foreign publisher
    k.repair(10.1, ask)
    assert asked[-1] == ("b", T0 + P, T0 + 3 * P) and len(asked) == 2   # a: too soon
    k.repair(10.4, ask)
    assert len(asked) == 4
    # The end known: the last steps are asked for though no later stamp shows a hole.
    for s in (T0 + P, T0 + 2 * P):
        k.file("a", s)
        k.file("b", s)
    assert k.complete(T0 + 3 * P)
    assert not k.complete(T0 + 5 * P)
    asked.clear()
    k.repair(20.0, ask)
    assert sorted(asked) == [("a", T0 + 4 * P, T0 + 5 * P), ("b", T0 + 4 * P, T0 + 5 * P)]
    # The optional ground truth is asked for once it has a message.
    k.file("gt", T0)
    asked.clear()
    k.repair(30.0, ask)
    assert ("gt", T0 + P, T0 + 5 * P) in asked


def test_a_new_episode_starts_the_grid_anew():
    k = _keeper()
    k.start(T0)
    k.file("a", T0)
    k.file("b", T0)
    assert k.settled_ns() == T0
    k.start(T0)                           # the same start again: nothing changes
    assert k.settled_ns() == T0
    k.start(T0 + 100 * P)
    assert k.settled_ns() == T0 + 99 * P


def test_a_new_episodes_steps_come_before_its_start_are_held():
    """The next episode starts on the same grid one step after the last one (no stamp
    reused): its first state, come before its tick, runs on from the old episode's steps;
    the new start must not forget it (it is filed once: a replay of it would be a
    duplicate the table does not file again, and the plant would wait for it)."""
    k = _keeper()
    k.start(T0)
    for s in range(T0, T0 + 10 * P, P):
        k.file("a", s)
        k.file("b", s)
    nxt = T0 + 10 * P
    k.file("a", nxt)                      # the new episode's first step, before its tick
    k.file("b", nxt + P)                  # and b's second, above a hole
    k.start(nxt)
    assert k.has("a", nxt) and not k.has("b", nxt) and k.has("b", nxt + P)
    k.file("b", nxt)
    assert k.settled_ns() == nxt
    late = T0 + 100 * P                   # a start off the old run: nothing of it held
    k.start(late)
    assert k.settled_ns() == late - P and not k.has("a", late)


def test_the_table_without_mcap_keeps_every_step_the_same_way():
    """The flight table's own subscriptions file into the keeper (on_filed/on_started)."""
    t = FlightTable()
    k = StepKeeper(P, LOCKSTEP_KEYS)
    for key in LOCKSTEP_KEYS:
        k.track(key)
    t.on_filed, t.on_started = k.file, k.start
    st = VehicleState()
    t.on_state(W.encode_state(T0, st))
    t.on_state(W.encode_state(T0, st))    # the same stamp again: filed once
    assert k.filed["state"] == 1
    assert k.start_ns is None
    t.on_episode(W.encode_time_reference(T0, T0, "plant"))
    assert k.start_ns == T0 and k.contig["state"] == T0
    assert k.settled_ns() == T0 - P       # the other topics have nothing yet


# -- a silent plant ------------------------------------------------------------------------
PAT = Patience(command_timeout=5.0, startup_timeout=60.0, record_timeout=30.0, lease=3.0)


def test_patience_is_the_plants_longest_own_wait_plus_the_lease():
    assert PAT.bound(False, False) == 8.0
    assert PAT.bound(True, False) == 63.0
    assert PAT.bound(False, True) == 33.0
    assert "command_timeout 5 s" in PAT.why(False, False) and "lease 3 s" in PAT.why(False, False)


def _looks(watch, start, end, mark=(1, 0), held=False, every=0.05, first=False):
    t, said = start, None
    while t <= end and said is None:
        said = watch.look(t, mark, first, False, held)
        t += every
    return t - every, said


def test_a_plant_heard_of_is_never_silent_and_one_silent_beyond_the_bound_is():
    w = PlantWatch(PAT, 0.0)
    for i in range(400):                  # a new status or state every look: 20 s
        assert w.look(i * 0.05, (i, i), False, False, False) is None
    t, said = _looks(w, 20.0, 100.0, mark=(399, 399))
    assert said is not None and 8.0 < t - 19.95 <= 8.0 + 0.05 + 1e-9
    assert "said nothing for 8.0 s" in said and "command_timeout 5 s" in said


def test_held_for_foreign_publishers_and_the_launchers_own_stall_are_not_silence():
    w = PlantWatch(PAT, 0.0, own_stall=1.0)
    _, said = _looks(w, 0.0, 60.0, held=True)
    assert said is None                   # the plant waits for them, and says so
    w = PlantWatch(PAT, 0.0, own_stall=1.0)
    assert w.look(0.0, (1, 0), False, False, False) is None
    assert w.look(7.0, (1, 0), False, False, False) is None    # the launcher was stopped
    assert w.look(7.05, (1, 0), False, False, False) is None
    t, said = _looks(w, 7.1, 60.0)
    assert said is not None and t > 7.0 + 8.0

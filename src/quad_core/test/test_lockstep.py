"""The plant's lockstep protocol (quad_core.lockstep), rule by rule, on an injected clock:
no DDS, no processes, no sleeps (docs/design.md, Lockstep)."""
from __future__ import annotations

import pytest

from quad_core import lockstep as L

P = 10_000_000          # 10 ms control period, ns
W = L.Settings(period_ns=P).watch_period


def machine(**kw) -> L.Lockstep:
    """A plant's protocol whose first episode started at t = 0 (wall time 0)."""
    m = L.Lockstep(L.Settings(period_ns=P, **kw), now=0.0)
    m.start(m.next_start_ns(-1), now=0.0)
    return m


def answer(m, stamp, now, thrust=20.0, torque=(0.0, 0.0, 0.0)) -> list:
    return m.offer("thrust", stamp, thrust, now) + m.offer("torque", stamp, torque, now)


def step(m, now) -> None:
    """Answer the current step and take it, as the node does."""
    acts = answer(m, m.ep.t_ns, now)
    assert [type(a) for a in acts] == [L.Step], acts
    m.advance()
    assert m.judge(L.RUNNING) is None
    m.sent(now)


def run_watchdog(m, t0, t1, ready=False) -> list:
    """The watchdog every watch_period from t0 to t1 (wall s); every action it returned."""
    out, k = [], 0
    while t0 + k * W <= t1 + 1e-9 and not ends(out):
        out += m.watch(t0 + k * W, ready)
        k += 1
    return out


def ends(acts) -> list:
    return [a for a in acts if isinstance(a, L.End)]


def test_thrust_and_torque_of_one_stamp_make_one_step():
    m = machine()
    assert m.offer("thrust", 0, 20.0, 0.001) == []
    acts = m.offer("torque", 0, (0.1, 0.0, 0.0), 0.002)
    assert acts == [L.Step(0, {"thrust": 20.0, "torque": (0.1, 0.0, 0.0)})]
    assert m.advance() == P and m.ep.steps == 1


def test_a_missing_answer_is_resent_every_resend_period_then_times_out():
    m = machine(command_timeout=5.0, resend_period=0.25)
    step(m, 0.0)                       # past the first step (which may wait for discovery)
    m.offer("thrust", P, 20.0, 0.01)   # torque never comes
    acts = run_watchdog(m, 0.02, 6.0)
    resends = acts.count(L.RESEND)
    assert 17 <= resends <= 20         # every 0.25 s for 5 s
    [end] = ends(acts)
    assert end.outcome == L.COMMAND_TIMEOUT and not end.last_state
    assert end.message == "no torque for t=0.010 s within 5.0 s"
    assert m.ep.resent_ticks == resends and not m.ep.running


def test_the_first_step_may_wait_for_discovery_as_long_as_startup_timeout():
    m = machine(command_timeout=5.0, startup_timeout=8.0)
    assert ends(run_watchdog(m, 0.02, 7.9)) == []
    [end] = ends(run_watchdog(m, 7.92, 9.0))
    assert "within 8.0 s" in end.message


def test_a_late_record_holds_the_step_then_times_out():
    m = machine(record_window_ns=P, record_timeout=60.0, resend_period=0.25)
    m.ack(0, 0.0)
    step(m, 0.0)                       # 0 -> P: P - 0 <= P
    acts = answer(m, P, 0.01)          # P -> 2P: 2P - 0 > P, the recorder is behind
    assert acts == [] and m.ep.held == L.Step(P, {"thrust": 20.0,
                                                 "torque": (0.0, 0.0, 0.0)})
    acts = run_watchdog(m, 0.02, 59.9)
    assert ends(acts) == [] and acts.count(L.RESEND) > 200      # the recorder is told
    [end] = ends(run_watchdog(m, 59.92, 61.0))
    assert end.outcome == L.RECORD_TIMEOUT
    assert end.message == "the recorder acknowledged nothing after t=0.000 s within 60.0 s"


def test_a_held_step_goes_on_when_the_recorder_acknowledges():
    m = machine(record_window_ns=2 * P)
    step(m, 0.0)
    assert answer(m, P, 0.01) == []          # P + P - (-1) > 2P: held
    [s] = m.ack(0, 0.03)
    assert s.stamp == P and m.ep.held is None
    assert m.ack(P, 0.04) == []              # stepped once


def test_the_record_window_counts_from_the_episode_start():
    m = machine(record_window_ns=2 * P)
    assert m.record_allows()                 # nothing acknowledged yet: t_0 may be flown
    step(m, 0.0)
    assert not m.record_allows()
    m.ack(0, 0.0)
    assert m.record_allows()
    m2 = machine(record_window_ns=2 * P)
    m2.abort()
    m2.start(m2.next_start_ns(-1), 1.0)      # episode 2 at t = P, nothing acknowledged
    assert m2.record_allows()


def test_the_last_allowed_step_is_where_a_plant_without_new_acks_stops():
    """last_allowed_ns (what fly waits for once it stops acknowledging) is the stamp the
    plant steps up to and not beyond."""
    for acked, want in ((-1, 3 * P), (0, 4 * P), (3 * P, 7 * P)):
        m = machine(record_window_ns=4 * P)
        if acked >= 0:
            m.ack(acked, 0.0)
        last = L.last_allowed_ns(m.acked_ns, m.ep.start_ns, P, 4 * P)
        step(m, 0.0)
        t = 0
        while True:
            m.ep.t_ns = t                    # the plant at t, answered: may it go on?
            if not m.record_allows():
                break
            t += P
        assert t == last == want


def test_a_foreign_publisher_holds_without_timeout_and_the_step_is_resent_after_grace():
    m = machine(command_timeout=5.0, foreign_grace=0.5, resend_period=100.0)
    step(m, 0.0)
    assert m.foreign.update({"/thrust": ["/backstepping", "/intruder"]}, 0.01)
    assert answer(m, P, 0.02) == []          # no step while someone else publishes
    acts = run_watchdog(m, 0.04, 30.0)       # held far beyond command_timeout
    assert acts == []
    assert m.ep.foreign_held_s == pytest.approx(30.0 - 0.02, abs=0.05)
    assert m.foreign.update({}, 30.0)        # gone
    assert answer(m, P, 30.1) == []          # still within foreign_grace
    assert run_watchdog(m, 30.12, 30.48) == []
    assert m.watch(30.5) == [L.RESEND]       # sent again once the grace is over
    assert run_watchdog(m, 30.52, 30.6) == []
    [s] = answer(m, P, 30.7)                 # answered again, by the graph alone
    assert s.stamp == P
    assert m.foreign.seen == {"/thrust": {"/backstepping", "/intruder"}}


def test_no_timeout_while_held_but_one_after_the_hold_if_nobody_answers():
    m = machine(command_timeout=5.0, foreign_grace=0.5)
    step(m, 0.0)
    m.foreign.update({"/state": ["/intruder", "/plant"]}, 0.0)
    assert ends(run_watchdog(m, 0.02, 20.0)) == []
    m.foreign.update({}, 20.0)
    [end] = ends(run_watchdog(m, 20.02, 27.0))
    assert end.outcome == L.COMMAND_TIMEOUT


def test_a_reset_mid_episode_aborts_it_and_starts_after_the_announced_tick():
    m = machine()
    step(m, 0.0)
    m.offer("thrust", P, 20.0, 0.01)
    end = m.abort()
    assert end.outcome == L.ABORTED and end.message == "reset" and not m.ep.running
    assert m.abort() is None                 # nothing under way
    announced = 2 * P                        # episode_time for t_(k+1) went out
    t0 = m.next_start_ns(announced)
    assert t0 == 3 * P
    m.start(t0, 1.0)
    ep = m.ep
    assert (ep.number, ep.start_ns, ep.t_ns, ep.steps, ep.resent_ticks, ep.answers) == \
        (2, 3 * P, 3 * P, 0, 0, {})
    # The old episode's stamps are not steps of this one.
    assert m.offer("thrust", P, 20.0, 1.01) == [
        L.Refuse("thrust: stale stamp (not a step of this episode)")]
    [s] = answer(m, 3 * P, 1.02)
    assert s.stamp == 3 * P


@pytest.mark.parametrize("stamp,kind", [(5 * P, L.CURRENT), (4 * P, L.PAST),
                                        (2 * P, L.PAST), (6 * P, L.FUTURE),
                                        (P, L.OFF_GRID), (4 * P + 1, L.OFF_GRID)])
def test_classify_stamp(stamp, kind):
    assert L.classify_stamp(stamp, 5 * P, 2 * P, P) == kind


def test_stamp_refusals_and_late_duplicates():
    m = machine()
    step(m, 0.0)
    step(m, 0.0)                             # t = 2P
    assert m.offer("thrust", 3 * P, 20.0, 0.0) == [L.Refuse("thrust: stamp from the future")]
    assert m.offer("torque", P + 7, (0, 0, 0), 0.0) == [
        L.Refuse("torque: stale stamp (not a step of this episode)")]
    assert m.offer("thrust", P, 20.0, 0.0) == []      # late duplicate: dropped, no error
    assert m.offer("thrust", None, None, 0.0) == []   # not even a message
    assert m.ep.answers == {}


def test_a_duplicate_answer_of_the_current_step_steps_once():
    m = machine(record_window_ns=2 * P)
    step(m, 0.0)
    assert answer(m, P, 0.01) == []          # held for the recorder
    assert answer(m, P, 0.02) == []          # the same answer again: dropped
    assert m.ep.held.stamp == P
    m2 = machine()
    assert m2.offer("thrust", 0, 20.0, 0.0) == []
    assert m2.offer("thrust", 0, 21.0, 0.0) == []     # the newer one of a key counts
    [s] = m2.offer("torque", 0, (0, 0, 0), 0.0)
    assert s.commands["thrust"] == 21.0


def test_a_refused_command_still_answers_its_step():
    m = machine()
    [s] = m.offer("thrust", 0, None, 0.0) + m.offer("torque", 0, (0, 0, 0), 0.0)
    assert s.commands == {"thrust": None, "torque": (0, 0, 0)}


def test_a_stalled_watchdog_does_not_count_its_own_stall_as_waiting():
    """A plant stopped for 6.4 s (kill -STOP) with command_timeout 5 s: the answers that
    came meanwhile are still queued when the watchdog runs first; the flight goes on."""
    m = machine(command_timeout=5.0)
    step(m, 0.0)
    assert m.watch(0.02) == []
    acts = m.watch(6.42)                     # the node was not scheduled for 6.4 s
    assert ends(acts) == [] and m.ep.running
    [s] = answer(m, P, 6.43)                 # the queued answers
    assert s.stamp == P


def test_a_watchdog_that_runs_counts_the_waiting():
    m = machine(command_timeout=5.0)
    step(m, 0.0)
    [end] = ends(run_watchdog(m, 0.02, 6.42))
    assert end.outcome == L.COMMAND_TIMEOUT


def test_a_stall_does_not_count_against_the_recorder_either():
    m = machine(record_window_ns=2 * P, record_timeout=1.0)
    step(m, 0.0)
    answer(m, P, 0.0)
    m.watch(0.02)
    assert ends(m.watch(3.0)) == [] and m.ep.held is not None


def test_a_failed_step_ends_the_episode_with_its_last_state_like_a_finished_one():
    m = machine(duration_ns=3 * P)
    step(m, 0.0)
    answer(m, P, 0.0)
    m.advance()
    end = m.judge("tumbled")
    assert end == L.End("tumbled", "tumbled", last_state=True) and not m.ep.running
    m2 = machine(duration_ns=2 * P)
    step(m2, 0.0)
    answer(m2, P, 0.0)
    m2.advance()
    assert m2.judge(L.RUNNING) == L.End(L.FINISHED, L.FINISHED, last_state=True)
    assert not m2.announces(3 * P)


def test_the_episode_time_of_the_next_step_is_announced_within_the_duration_only():
    m = machine(duration_ns=2 * P)
    assert m.announces(P) and m.announces(2 * P) and not m.announces(3 * P)


def test_answers_after_the_end_are_ignored():
    m = machine()
    m.abort()
    assert answer(m, 0, 0.0) == [] and m.ack(0, 0.0) == []


def start_machine(**kw) -> L.Lockstep:
    return L.Lockstep(L.Settings(period_ns=P, **kw), now=0.0)


def test_autostart_waits_for_the_controllers_then_starts():
    m = start_machine(autostart=True, startup_timeout=60.0)
    assert run_watchdog(m, 0.02, 1.0, ready=False) == []
    assert m.watch(1.02, ready=True) == [L.START]


def test_an_intruder_before_the_start_holds_it_and_counts_as_held():
    m = start_machine(autostart=True, foreign_grace=0.5, startup_timeout=60.0)
    m.foreign.update({"/state": ["/intruder", "/plant"]}, 0.0)
    assert run_watchdog(m, 0.02, 10.0, ready=True) == []
    m.foreign.update({}, 10.0)
    assert run_watchdog(m, 10.02, 10.48, ready=True) == []    # the grace
    assert m.watch(10.5, ready=True) == [L.START]
    m.start(m.next_start_ns(-1), 10.5)
    assert m.ep.number == 1 and m.ep.foreign_held_s == pytest.approx(10.5, abs=0.05)


@pytest.mark.parametrize("autostart,why", [
    (False, "nobody started an episode (~/reset) within startup_timeout"),
    (True, "controllers did not appear within startup_timeout")])
def test_an_intruder_that_never_leaves_is_named_in_the_outcome(autostart, why):
    m = start_machine(autostart=autostart, startup_timeout=60.0)
    m.foreign.update({"/state": ["/intruder", "/plant"]}, 0.0)
    [end] = ends(run_watchdog(m, 0.02, 61.0, ready=True))
    assert end.outcome == L.COMMAND_TIMEOUT and end.give_up
    assert end.message == f"{why}; held: foreign publishers on /state from /intruder, /plant"
    assert m.ep.foreign_held_s == pytest.approx(60.0, abs=0.05)


def test_nobody_starting_is_a_give_up_after_startup_timeout():
    m = start_machine(autostart=False, startup_timeout=1.0)
    [end] = ends(run_watchdog(m, 0.02, 2.0))
    assert end.give_up and end.message.endswith("within startup_timeout")
    assert m.ep.number == 1 and m.ep.outcome == L.COMMAND_TIMEOUT


def test_settings_from_parameter_values():
    v = {"control_period": 0.01, "duration": 200.0, "command_timeout": 5.0,
         "resend_period": 0.25, "startup_timeout": 60.0, "autostart": False,
         "record_window": 200, "record_timeout": 60.0, "foreign_grace": 0.5}
    s = L.Settings.from_values(v)
    assert (s.period_ns, s.duration_ns, s.record_window_ns) == (P, 200 * 10**9, 200 * P)

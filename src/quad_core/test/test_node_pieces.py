"""The pieces every node is made of, each alone on a stand-in node (conftest.FakeNode): no
DDS, no processes, no sleeps. StampSync pairs inputs by stamp, SourceGuard takes a topic
only from its one publisher, ReplayCache re-sends what a recorder missed, LockstepInputs
answers a re-sent tick again and moves the node's clock to each step (StepClock), Refusals
counts and reports what was refused."""
from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from std_msgs.msg import String

from quad_core.lockstep_inputs import LockstepInputs
from quad_core.refusals import Refusals
from quad_core.replay import REPLAY_REQUEST_TOPIC, ReplayCache, replay_topic
from quad_core.source_guard import SourceGuard, guarded_subscription
from quad_core.stamp_sync import StampSync


class Counted:
    """What a Refusals records, for the pieces that report to one."""

    def __init__(self):
        self.refused, self.faults = [], []

    def refuse(self, reason):
        self.refused.append(reason)

    def fault(self, reason):
        self.faults.append(reason)


# -- StampSync -------------------------------------------------------------------------
def test_stamp_sync_fires_once_every_input_has_the_same_stamp():
    fired = []
    s = StampSync(["a", "b"], lambda stamp, slot: fired.append((stamp, dict(slot))))
    assert s.add("a", 10, 1) == "waiting"
    assert s.add("b", 20, 2) == "waiting"          # another stamp: a slot of its own
    assert s.add("b", 10, 3) == "fired"
    assert fired == [(10, {"a": 1, "b": 3})]
    assert s.add("a", 20, 4) == "fired"
    assert fired[-1] == (20, {"a": 4, "b": 2})


def test_stamp_sync_refuses_old_stamps_and_drops_what_a_newer_step_overtook():
    fired = []
    s = StampSync(["a", "b"], lambda stamp, slot: fired.append(stamp))
    s.add("a", 10, 0)                               # b's 10 never comes
    s.add("a", 20, 0)
    assert s.add("b", 20, 0) == "fired"
    assert s.pending == {}                          # stamp 10 went with it
    assert s.add("b", 10, 0) == "stale"
    assert s.add("a", 20, 0) == "stale"             # the fired stamp itself
    s.reset()
    assert s.add("a", 5, 0) == "waiting"            # a new episode starts again low


def test_stamp_sync_keeps_at_most_max_pending_stamps_dropping_the_oldest():
    s = StampSync(["a", "b"], lambda stamp, slot: None, max_pending=3)
    for stamp in (1, 2, 3, 4):
        s.add("a", stamp, 0)
    assert sorted(s.pending) == [2, 3, 4]


# -- SourceGuard -----------------------------------------------------------------------
def test_a_topic_with_its_one_publisher_is_taken(node):
    node.graph["/state"] = ["plant"]
    got = []
    sub, guard = guarded_subscription(node, object, "state", got.append, None)
    sub.callback("m1")
    assert got == ["m1"] and guard.refused == 0


def test_a_second_publisher_is_refused_and_named_until_it_leaves(node, clock):
    node.graph["/state"] = ["plant"]
    refusals, got = Counted(), []
    sub, guard = guarded_subscription(node, object, "state", got.append, None, refusals)
    sub.matched(1)
    node.graph["/state"] = ["plant", "intruder"]
    sub.matched(2)
    assert node.logger.lines[-1][0] == "warning"
    assert "/plant" in node.logger.lines[-1][1] and "/intruder" in node.logger.lines[-1][1]
    sub.callback("theirs or ours")
    assert got == [] and guard.refused == 1
    assert refusals.refused == ["state: foreign publisher (2 publishers)"]
    node.graph["/state"] = ["plant"]
    sub.matched(1)
    assert node.logger.lines[-1] == ("info", "/state: one publisher again; its messages "
                                             "are taken")
    sub.callback("ours")
    assert got == ["ours"]


def test_a_message_of_a_publisher_that_left_is_refused_until_its_unmatched_event(node):
    node.graph["/state"] = ["plant", "intruder"]
    sub, guard = guarded_subscription(node, object, "state", lambda m: None, None)
    sub.matched(2)
    node.graph["/state"] = ["plant"]        # gone from the middleware, its event not run yet
    assert not guard.ok()
    sub.matched(1)
    assert guard.ok()


def test_a_graph_count_that_lags_the_events_is_asked_again_at_most_every_10_ms(node, clock):
    node.graph["/state"] = ["plant", "leaving"]
    sub, guard = guarded_subscription(node, object, "state", lambda m: None, None)
    sub.live = 1
    sub.matched(1)              # the events and the middleware say one, the graph still two
    assert guard.in_graph == 2
    assert not guard.ok()       # looked again: still two
    node.graph["/state"] = ["plant"]
    clock.t += 0.005
    assert not guard.ok()       # within 10 ms of the last look: not asked again
    clock.t += 0.01
    assert guard.ok() and guard.in_graph == 1


def test_a_new_subscription_matching_one_of_two_publishers_first_refuses(node):
    node.graph["/state"] = ["plant", "intruder"]
    sub, guard = guarded_subscription(node, object, "state", lambda m: None, None)
    sub.matched(1)                           # one matched so far, the graph knows two
    assert node.logger.lines[-1][0] == "warning"
    assert not guard.ok()


def test_a_lone_publisher_that_is_not_the_expected_node_is_refused(node, clock):
    """The graph's own publisher dropped from discovery (a starved process: its lease ran
    out) leaves a foreign one alone on the topic: with the publisher's name known, its
    messages are still refused, and the graph's own are taken once it is back alone."""
    node.graph["/thrust"] = ["controller", "intruder"]
    refusals, got = Counted(), []
    sub, guard = guarded_subscription(node, object, "thrust", got.append, None, refusals,
                                      expected="/controller")
    sub.matched(2)
    node.graph["/thrust"] = ["intruder"]
    sub.matched(1)
    sub.callback("theirs")
    assert got == [] and refusals.refused == ["thrust: foreign publisher (not /controller)"]
    node.graph["/thrust"] = ["controller"]
    clock.t += 0.02
    sub.callback("ours")                     # the graph looked at again: the node is back
    assert got == ["ours"]
    # Without a name to expect, a lone publisher is taken, whoever it is.
    node.graph["/torque"] = ["intruder"]
    sub, _ = guarded_subscription(node, object, "torque", got.append, None)
    sub.matched(1)
    sub.callback("anyone's")
    assert got[-1] == "anyone's"


# -- ReplayCache -----------------------------------------------------------------------
def test_replay_topics_sit_beside_the_topic():
    assert replay_topic("/ns/state") == "/ns/replay/state"
    assert replay_topic("/clock") == "/replay/clock"


def test_a_replay_request_re_sends_the_steps_asked_for_in_order(node):
    cache = ReplayCache(node, depth=3)
    pub = cache.add(node.create_publisher(String, "state", None))
    for stamp in (10, 20, 30, 40):
        cache.publish(pub, stamp, f"s{stamp}".encode())
    assert pub.sent == [b"s10", b"s20", b"s30", b"s40"]
    assert list(cache.cache["/state"]) == [20, 30, 40]          # the last ``depth``
    replay = node.publisher("/replay/state")
    assert replay.msg_type is String
    request = node.subscription(REPLAY_REQUEST_TOPIC).callback
    request(String(data="/state 15 30"))
    assert replay.sent == [b"s20", b"s30"]
    for bad in ("/state 15", "/state a b", "/other 0 100", ""):
        request(String(data=bad))                # malformed or not ours: nothing
    assert replay.sent == [b"s20", b"s30"]


# -- LockstepInputs --------------------------------------------------------------------
def decode(data):
    """(stamp, value, reason) of a test message (stamp, value) or (stamp, None, reason)."""
    stamp, value, *why = data
    return stamp, value, why[0] if why else ""


def inputs_of(node, replay=None):
    refusals, answers = Counted(), []
    for topic in ("state", "reference"):
        node.graph["/" + topic] = ["plant"]
    out = node.create_publisher(String, "thrust", None)

    def on_inputs(stamp, values):
        answers.append((stamp, dict(values)))
        li.publish((out, f"u{stamp}".encode()))
    li = LockstepInputs(node, refusals, [("state", object, "state", decode),
                                         ("reference", object, "reference", decode)],
                        on_inputs, replay)
    return li, refusals, answers, out


def test_paired_inputs_are_answered_once_and_a_re_sent_tick_gets_the_answer_again(node):
    li, refusals, answers, out = inputs_of(node)
    state, ref = node.subscription("state"), node.subscription("reference")
    assert state.raw and ref.raw
    state.callback((10, "x"))
    ref.callback((10, "r"))
    assert answers == [(10, {"state": "x", "reference": "r"})] and out.sent == [b"u10"]
    state.callback((10, "x"))                # the plant re-sends the tick
    assert out.sent == [b"u10", b"u10"] and len(answers) == 1
    state.callback((5, "old"))
    assert refusals.refused == ["state: stale or out-of-order stamp"]
    ref.callback((20, None, "reference: position not finite or absurd"))
    assert refusals.refused[-1] == "reference: position not finite or absurd"
    li.reset()
    state.callback((10, "x"))                # a new episode: nothing answered yet
    assert out.sent == [b"u10", b"u10"]
    ref.callback((10, "r"))
    assert out.sent[-1] == b"u10" and len(answers) == 2


def test_the_node_clock_follows_the_steps_answered_never_going_back(node, monkeypatch):
    monkeypatch.delenv("QUAD_CLOCK", raising=False)
    li, _, answers, _ = inputs_of(node)
    assert node.clock.ns is None
    node.subscription("state").callback((10, "x"))
    assert node.clock.ns is None             # a step is taken once all its inputs are in
    node.subscription("reference").callback((10, "r"))
    assert node.clock.ns == 10 and len(answers) == 1
    li.reset()                               # a reset, then an older stamp: still 10
    node.subscription("state").callback((5, "x"))
    node.subscription("reference").callback((5, "r"))
    assert node.clock.ns == 10 and len(answers) == 2


def test_answers_are_kept_for_replays_by_stamp(node):
    cache = ReplayCache(node)
    li, _, _, out = inputs_of(node, cache)
    cache.add(out)
    node.subscription("state").callback((30, "x"))
    node.subscription("reference").callback((30, "r"))
    assert cache.cache["/thrust"] == {30: b"u30"} and out.sent == [b"u30"]


# -- Refusals --------------------------------------------------------------------------
def refusals_of(node):
    r = Refusals(node, period=2.0, stamp=lambda: Time(sec=7))
    return r, node.publisher("/diagnostics")


def test_the_first_refusal_is_reported_at_once_later_ones_at_most_once_a_period(node, clock):
    r, diag = refusals_of(node)
    r.refuse("state: stale")
    assert len(node.logger.lines) == 1 and "state: stale; 1 since the last report" in \
        node.logger.lines[0][1]
    clock.t += 1.0
    r.refuse("state: stale")
    r.refuse("thrust: absurd")
    assert len(node.logger.lines) == 1          # within the period: counted, not logged
    period, flush = node.timers[0]
    assert period == 2.0
    flush()                                     # the timer reports what came in since
    assert "2 since the last report; 3 refused in all" in node.logger.lines[-1][1]
    flush()
    assert len(node.logger.lines) == 2          # nothing new: silent
    assert r.counts == {"state: stale": 2, "thrust: absurd": 1} and r.total == 3
    st = diag.sent[-1].status[0]
    assert diag.sent[-1].header.stamp.sec == 7 and st.name == "/fake"
    assert st.level == DiagnosticStatus.WARN and st.message == "3 refused inputs"
    assert {(kv.key, kv.value) for kv in st.values} == {("refused: state: stale", "2"),
                                                        ("refused: thrust: absurd", "1")}


def test_faults_are_counted_apart_from_refused_input(node, clock):
    r, diag = refusals_of(node)
    r.fault("OSQP did not solve: maximum iterations reached")
    assert r.total == 0 and r.faults == {"OSQP did not solve: maximum iterations reached": 1}
    st = diag.sent[-1].status[0]
    assert st.level == DiagnosticStatus.WARN and st.message == "1 faults"
    assert "faults:" in node.logger.lines[-1][1]


def test_a_node_with_nothing_refused_reports_ok(node):
    r, diag = refusals_of(node)
    r.publish({"episodes": 3})
    st = diag.sent[-1].status[0]
    assert st.level == DiagnosticStatus.OK and st.message == "ok"
    assert [(kv.key, kv.value) for kv in st.values] == [("episodes", "3")]


def test_the_container_publishes_in_its_thread_unless_told_otherwise():
    from quad_core.dds import PUBLICATION_MODE_VAR, publish_in_thread
    assert publish_in_thread({})[PUBLICATION_MODE_VAR] == "SYNCHRONOUS"
    assert publish_in_thread({PUBLICATION_MODE_VAR: "ASYNCHRONOUS"}) == \
        {PUBLICATION_MODE_VAR: "ASYNCHRONOUS"}                    # the user's choice wins
    other = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
    assert publish_in_thread(dict(other)) == other               # Fast DDS's variable only

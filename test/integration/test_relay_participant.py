"""A lockstep participant added from outside the stack: the pass-through node
``tools/relay.py`` declares its topic ``reference_relayed`` through the entry point group
quad_core.participants (``tools/relay_participant``, put on PYTHONPATH for the graph's
processes), and nothing of the plant, the recorder or the launcher names it. The graph
then treats it as its own: the launcher waits for it before the first tick, flight.mcap
holds every step of it (the steps the relay loses come back through its replays, while
the plant's record window holds the flight) and the record check counts them, and the
plant's foreign-publisher watch holds the flight while a second node publishes on it. The flight itself is the
graph's flight without the relay, byte for byte."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader

from flights import fly
from harness import wait_for
from quad_core import wire as W
from quad_core.qos import QOS_LATCHED_READER, QOS_LOCKSTEP_PUB

TOOLS = Path(__file__).parent / "tools"
PARTICIPANT = TOOLS / "relay_participant"
RELAYED = "/reference_relayed"
DURATION = 20.0
LOST = 30             # steps the relay loses at the start


def _participant_env(env: dict) -> dict:
    env = dict(env)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PARTICIPANT), env.get("PYTHONPATH"))
                                        if p)
    return env


def _launch(tmp_path, name, env, domain):
    log = open(tmp_path / f"{name}.out", "w")
    cmd = [sys.executable, "-m", "quad_bringup.launcher", "--runs-dir", str(tmp_path),
           "--name", name, "--no-plots", "--domain-id", str(domain),
           "--duration", str(DURATION)]
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, text=True, env=env), log


def _statuses(graph) -> list:
    from diagnostic_msgs.msg import DiagnosticStatus
    seen = []
    graph.node.create_subscription(DiagnosticStatus, "status", lambda m: seen.append(m.message),
                                   QOS_LATCHED_READER)
    return seen


def _intrude(graph, statuses, launcher_out: Path) -> None:
    """A second publisher on the relay's topic (the probe): once the plant holds the flight
    for it, naming it, and the recorder says it refuses the topic's messages, it sends a few
    plausible references (which the recorder must leave out), then it leaves. (Sent before
    the recorder has seen it, a message can be taken: the first message of a publisher
    created on a participant already discovered races the recorder's SourceGuard under
    load; not what this test is about.)"""
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    from quad_core.types import Reference
    pub = graph.node.create_publisher(MultiDOFJointTrajectory, RELAYED.lstrip("/"),
                                      QOS_LOCKSTEP_PUB)
    sent = [0]

    def send():
        if pub.get_subscription_count() > 0:         # the recorder's reader matched
            pub.publish(W.encode_reference(1, sent[0] * 10_000_000, Reference(
                1.0, (0.0, 0.0, 1.0), (0.0,) * 3, (0.0,) * 3, 0.0, 0.0)))
            sent[0] += 1
        return sent[0] >= 3
    try:
        wait_for(lambda: any(f"foreign publishers on {RELAYED} from" in m and "/probe" in m
                             for m in statuses), 60,
                 f"the plant to hold the flight for a second publisher on {RELAYED}")
        wait_for(lambda: f"{RELAYED}: 2 publishers" in launcher_out.read_text(), 60,
                 f"the recorder to refuse {RELAYED}'s messages")
        wait_for(send, 60, f"the probe's messages on {RELAYED} to be sent")
    finally:
        graph.node.destroy_publisher(pub)


def _relayed_is_reference(mcap: Path) -> int:
    """Every recorded relayed message is the reference of its step, byte for byte; returns
    how many steps the relay's channel holds."""
    by_topic = {"/reference": {}, RELAYED: {}}
    with open(mcap, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=list(by_topic)):
            stamp = W.decode_reference(message.data)[0]
            by_topic[channel.topic].setdefault(stamp, set()).add(bytes(message.data))
    ref, relayed = by_topic["/reference"], by_topic[RELAYED]
    for stamp, datas in relayed.items():
        assert datas == ref.get(stamp), f"{RELAYED} at {stamp} ns is not /reference's message"
    return len(relayed)


def test_a_relay_declared_by_an_entry_point_is_waited_for_recorded_and_watched(tmp_path,
                                                                               graph):
    p, clean, s = fly(tmp_path, "alone", "--duration", str(DURATION), "--no-plots")
    assert p.returncode == 0 and s["record"]["complete"], p.stderr[-2000:]
    assert RELAYED not in s["record"]["mcap_stamps"]

    env = _participant_env(graph.env)
    statuses = _statuses(graph)
    launcher, log = _launch(tmp_path, "relayed", env, graph.domain)
    relay = None
    try:
        # The launcher does not start the flight while a declared participant is missing.
        out = tmp_path / "relayed.out"
        wait_for(lambda: f"still waiting for {RELAYED}" in out.read_text(), 120,
                 f"the launcher to wait for {RELAYED}")
        assert not (tmp_path / "relayed" / "flight.csv").exists() or \
            (tmp_path / "relayed" / "flight.csv").read_text().count("\n") <= 1
        # It loses its first steps: the recorder gets them through the relay's replays.
        relay = subprocess.Popen([sys.executable, str(TOOLS / "relay.py"), "--lose-first",
                                  str(LOST)], env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True)
        csv = tmp_path / "relayed" / "flight.csv"
        wait_for(lambda: csv.exists() and csv.read_text().count("\n") > 1, 120,
                 "the flight to be under way")
        _intrude(graph, statuses, out)
        code = launcher.wait(timeout=300)
    finally:
        if launcher.poll() is None:
            launcher.send_signal(signal.SIGINT)
            launcher.wait(60)
        log.close()
        if relay is not None:
            relay.send_signal(signal.SIGINT)
            relay_out = relay.communicate(timeout=30)[0]
    assert code == 0, out.read_text()[-3000:]
    assert relay.returncode == 0, relay_out
    run = tmp_path / "relayed"
    s = json.loads((run / "summary.json").read_text())
    steps = s["steps"]
    assert s["exit_status"] == "finished" and s["record"]["complete"], s["record"]
    # Recorded completely: every step, checked by the record check, and each one the
    # reference it relays.
    assert s["record"]["mcap_stamps"][RELAYED] == steps + 1, s["record"]
    assert _relayed_is_reference(run / "flight.mcap") == steps + 1
    assert s["mcap_replayed_messages"] >= LOST
    # Watched: the plant held the flight while the probe published on it, and the
    # recorder left the probe's messages out.
    assert f"{RELAYED}:" in s["record"]["foreign_publishers_seen"]
    assert "/probe" in s["record"]["foreign_publishers_seen"]
    assert s["held_for_foreign_publishers_s"] > 0.0
    assert RELAYED in s["mcap_refused_foreign"], s["mcap_refused_foreign"]
    # ... and the flight is the graph's flight without the relay.
    assert (run / "flight.csv").read_bytes() == (clean / "flight.csv").read_bytes()

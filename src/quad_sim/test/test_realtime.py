"""Real-time mode's inputs (quad_sim.realtime): the stamp checks shared with the lockstep
protocol (quad_core.lockstep.classify_stamp), the command window and the failsafe's hand-over."""
from __future__ import annotations

from quad_core.lockstep import Episode
from quad_sim.failsafe import Failsafe
from quad_sim.realtime import RealtimeInputs
from quad_core.types import VehicleState

P = 10_000_000


def episode(t_ns=10 * P, start_ns=2 * P):
    return Episode(number=1, start_ns=start_ns, t_ns=t_ns, running=True)


def test_a_command_is_taken_only_within_the_window_on_the_episode_grid():
    rt, ep = RealtimeInputs(0.0), episode()
    take = lambda stamp: rt.take("thrust", stamp, 20.0, 0.0, ep, P, 0.05)  # noqa: E731
    assert take(11 * P) == "thrust: stamp from the future"
    assert take(P) == "thrust: stamp outside the command window"          # before the start
    assert take(9 * P + 1) == "thrust: stamp outside the command window"  # off the grid
    assert take(4 * P) == "thrust: stamp outside the command window"      # 60 ms old
    assert take(8 * P) is None and rt.latest["thrust"] == (8 * P, 20.0)
    assert take(7 * P) == "thrust: out-of-order stamp"


def test_silence_hands_over_to_the_failsafe_and_back_and_a_stall_is_not_silence():
    rt, ep = RealtimeInputs(0.0), episode()
    fs = Failsafe(1.0, 9.81, (0.01, 0.01, 0.02), 30.0)
    s = VehicleState(0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0),
                     (0.0, 0.0, 0.0))
    rt.take("thrust", 10 * P, 9.81, 0.0, ep, P, 0.25)
    rt.take("torque", 10 * P, (0.0, 0.0, 0.0), 0.0, ep, P, 0.25)
    cmd, note = rt.command(0.01, 0.01, 0.5, fs, s, ep.t_ns)
    assert cmd == (9.81, 0.0, 0.0, 0.0) and note is None
    cmd, note = rt.command(3.0, 0.01, 0.5, fs, s, ep.t_ns)      # the loop itself stalled
    assert note is None and rt.failsafe_since is None
    now = 3.0
    while note is None:
        now += 0.01
        cmd, note = rt.command(now, 0.01, 0.5, fs, s, ep.t_ns)
    assert note[0] == "warning" and note[1].startswith("failsafe: no thrust and torque")
    assert 3.47 < now < 3.53                 # 0.5 s after the loop ran again
    rt.take("thrust", 10 * P, 9.81, now, ep, P, 0.25)
    rt.take("torque", 10 * P, (0.0, 0.0, 0.0), now, ep, P, 0.25)
    cmd, note = rt.command(now + 0.01, 0.01, 0.5, fs, s, ep.t_ns)
    assert note == ("info", "controllers are back: normal control resumed")


def test_a_loop_that_ticks_late_every_time_still_reaches_the_failsafe():
    """Commands refused by the thousand (a flood of foreign messages) slow the plant's own
    loop: each tick comes late, yet silence must still hand over, after timeout/period ticks;
    while commands are taken, late ticks are not silence."""
    rt, ep = RealtimeInputs(0.0), episode()
    fs = Failsafe(1.0, 9.81, (0.01, 0.01, 0.02), 30.0)
    s = VehicleState(0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0),
                     (0.0, 0.0, 0.0))
    now, note = 0.0, None
    for _ in range(200):                      # taken every tick, each tick 30 ms late
        now += 0.04
        rt.take("thrust", 10 * P, 9.81, now, ep, P, 0.25)
        rt.take("torque", 10 * P, (0.0, 0.0, 0.0), now, ep, P, 0.25)
        cmd, note = rt.command(now, 0.01, 0.5, fs, s, ep.t_ns)
        assert note is None and cmd == (9.81, 0.0, 0.0, 0.0)
    start, ticks = now, 0
    while note is None:                       # then nothing taken, still 4x late
        now += 0.04
        ticks += 1
        cmd, note = rt.command(now, 0.01, 0.5, fs, s, ep.t_ns)
        assert ticks < 100
    assert note[0] == "warning" and ticks == 50     # 51 ticks since the last one taken
    assert abs((now - start) - 50 * 0.04) < 1e-9

"""The plant's onboard failsafe levels a tilted, spinning vehicle and lets it down slowly."""

from quad_sim.failsafe import Failsafe
from quad_sim.plant import Outcome, Plant
from quad_sim.vehicle import PAPER


def test_failsafe_levels_holds_then_descends():
    p = PAPER
    fs = Failsafe(p.mass, p.gravity, (p.ixx, p.iyy, p.izz), 0.9 * p.max_thrust())
    plant = Plant(p)
    plant.reset(position=(0.0, 0.0, 10.0), euler=(0.4, -0.3, 0.0), velocity=(1.0, 0.0, -1.0),
                omega=(1.0, -1.0, 0.5))
    zs, vzs = [], []
    for k in range(600):                      # 6 s at 100 Hz
        out = plant.step(fs.command(plant.state(), k * 0.01), 0.01)
        assert out == Outcome.RUNNING
        zs.append(plant.s[2])
        vzs.append(plant.s[5])
    phi, theta, _ = plant.state().euler()
    assert abs(phi) < 1e-3 and abs(theta) < 1e-3
    assert abs(plant.s[5] + fs.descent_rate) < 0.02      # descending at 0.5 m/s
    assert min(zs[:100]) > 9.5               # the 1 m/s sink is caught during the hold
    assert min(vzs[200:]) > -0.6             # never faster down than the descent rate
    assert zs[-1] > 10.0 - 0.5 - 0.5 * 5.0 - 0.3

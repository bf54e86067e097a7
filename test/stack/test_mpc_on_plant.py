"""The LPV-MPC attitude loop closed around the simulated plant (no position loop)."""
from quad_core.contract import omega_d
from quad_mpc.config import MpcConfig
from quad_mpc.mpc import LpvMpc
from quad_sim.plant import Plant
from quad_sim.vehicle import PAPER

FAST = dict(ts=0.01, horizon=10, control_horizon=5, q=(1e5,) * 3, p=(1e5,) * 3, r=(1, 1, 1),
            q_rate=(300,) * 3)


def test_closed_loop_roll_step_on_plant():
    mpc = LpvMpc(MpcConfig(**FAST))
    plant = Plant(PAPER)
    plant.reset(position=(0.0, 0.0, 10.0))
    sp = (0.1, 0.0, 0.0)
    hist = []
    for _ in range(100):                     # 1 s at 100 Hz
        meas = plant.measure()
        res = mpc.update(meas.euler(), meas.euler_rates(), sp, omega_d(plant.omega))
        assert res.status == "solved"
        plant.step((PAPER.mass * PAPER.gravity, *res.torque), 0.01)
        hist.append(plant.state().euler())
    roll, pitch, yaw = plant.state().euler()
    assert abs(roll - 0.1) < 1e-3
    assert abs(pitch) < 1e-3 and abs(yaw) < 1e-3
    assert max(abs(h[0]) for h in hist) < 0.1 * 1.1           # no big overshoot
    assert mpc.failures == 0

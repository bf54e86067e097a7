"""The peer: RotorPy flying its own SE3 controller on our helix, run in .venv-peer.

``python peer_rotorpy.py SPEC_JSON`` (bench.py's ``peer`` section, through peer.py) prints
one JSON object: RotorPy's version, the simulated and wall seconds of one
``Environment.run`` and their ratio (the real-time factor), its CPU time per step, the exit
status and the tracking error. SPEC_JSON (peer.flight_spec): ``helix`` (our
quad_trajectory Helix's fields, read from the default config), ``duration`` s,
``control_period`` s, ``initial_position`` (the plant's), ``vehicle`` (a module of
rotorpy.vehicles: ``crazyflie`` is RotorPy's own example vehicle), ``seed``.

Only numpy and the standard library at import: :class:`HelixFlatOutputs` is unit-tested
in the stack's venv (test_peer_helix.py), where RotorPy is not installed.
"""
from __future__ import annotations

import json
import math
import sys
import time

import numpy as np


class HelixFlatOutputs:
    """quad_trajectory's ``paper_helix`` as a RotorPy trajectory: ``update(t)`` gives the
    flat outputs RotorPy's controllers take (x and its first four derivatives, yaw and its
    first two). x = c_x + A cos(w t), y = c_y + A sin(w t), z = z0 + v_z t, w = 2 pi / T,
    yaw constant; jerk and snap are the exact derivatives of the same formulas."""

    def __init__(self, radius, period, climb_rate, center, z0, yaw):
        if period <= 0.0:
            raise ValueError(f"period must be positive, got {period}")
        self.radius, self.period, self.climb_rate = float(radius), float(period), float(climb_rate)
        self.center = (float(center[0]), float(center[1]))
        self.z0, self.yaw = float(z0), float(yaw)
        self.omega = 2.0 * math.pi / self.period

    def update(self, t):
        a, w = self.radius, self.omega
        c, s = math.cos(w * t), math.sin(w * t)
        return {"x": np.array([self.center[0] + a * c, self.center[1] + a * s,
                               self.z0 + self.climb_rate * t]),
                "x_dot": np.array([-a * w * s, a * w * c, self.climb_rate]),
                "x_ddot": np.array([-a * w**2 * c, -a * w**2 * s, 0.0]),
                "x_dddot": np.array([a * w**3 * s, -a * w**3 * c, 0.0]),
                "x_ddddot": np.array([a * w**4 * c, a * w**4 * s, 0.0]),
                "yaw": self.yaw, "yaw_dot": 0.0, "yaw_ddot": 0.0}


def fly(spec: dict) -> dict:
    import importlib
    from importlib.metadata import version
    import scipy
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.vehicles.multirotor import Multirotor

    params = importlib.import_module(f"rotorpy.vehicles.{spec['vehicle']}_params").quad_params
    np.random.seed(int(spec["seed"]))          # RotorPy's IMU and motion-capture noise
    hover = math.sqrt(params["mass"] * 9.81 / (params["num_rotors"] * params["k_eta"]))
    start = {"x": np.array(spec["initial_position"], dtype=float), "v": np.zeros(3),
             "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3),
             "rotor_speeds": np.full(params["num_rotors"], hover)}
    traj = HelixFlatOutputs(**spec["helix"])
    # RotorPy's loop as its examples run it: one controller update per step of 1/sim_rate,
    # the vehicle integrated over the step by scipy's solve_ivp (RK45), its default IMU and
    # motion capture sampled every step, no wind, no plots.
    env = Environment(vehicle=Multirotor(params, initial_state=start),
                      controller=SE3Control(params), trajectory=traj,
                      sim_rate=1.0 / spec["control_period"])
    t0, c0 = time.perf_counter(), time.process_time()
    res = env.run(t_final=spec["duration"], terminate=False, plot=False, animate_bool=False,
                  verbose=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = res["time"]
    err = np.linalg.norm(res["state"]["x"] - res["flat"]["x"], axis=1)
    late = t >= min(5.0, float(t[-1]))
    return {"rotorpy": version("rotorpy"), "numpy": np.__version__, "scipy": scipy.__version__,
            "python": sys.version.split()[0], "vehicle": spec["vehicle"],
            "sim_rate_hz": env.sim_rate, "steps": int(len(t) - 1), "sim_s": float(t[-1]),
            "wall_s": wall, "real_time_factor": float(t[-1]) / wall,
            "ms_per_step": 1e3 * wall / max(1, len(t) - 1),
            "cpu_ms_per_step": 1e3 * cpu / max(1, len(t) - 1), "exit": res["exit"].name,
            "max_error_after_5s_m": float(err[late].max()), "final_error_m": float(err[-1])}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    print(json.dumps(fly(json.loads(argv[0]))), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

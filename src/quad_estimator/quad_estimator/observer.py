"""The sensors and the filter between a plant and its controllers in one process (ROS-free):
what the estimator node does in the graph, for tests and design studies
(quad_sim.inprocess.fly's ``observer``)."""
from __future__ import annotations

import numpy as np

from quad_core.types import VehicleState
from quad_estimator import eskf
from quad_estimator.fusion import DelayedFusion, FilterSettings
from quad_sim.sensors import ICM42688P, PRIMEX13, Imu, Mocap, SensorSuite


def state_of(est, t: float) -> VehicleState:
    """The VehicleState the controllers get from an Estimate."""
    x = est.x
    return VehicleState(t, tuple(map(float, x.p)), tuple(map(float, x.v)),
                        tuple(map(float, x.q)), tuple(map(float, est.omega)))


def errors(est, truth: VehicleState) -> np.ndarray:
    """truth (-) estimate in position, velocity and attitude (9)."""
    q = np.asarray(truth.quat)
    return np.concatenate([np.asarray(truth.position) - est.x.p,
                           np.asarray(truth.velocity) - est.x.v,
                           eskf.quat_log(eskf.quat_mul(eskf.quat_conj(est.x.q), q))])


def nees(est, truth: VehicleState) -> tuple:
    """(position, velocity, attitude) normalised estimation error squared, 3 dof each."""
    e = errors(est, truth)
    out = []
    for k, sl in enumerate((eskf.P, eskf.V, eskf.TH)):
        ek = e[3 * k:3 * k + 3]
        out.append(float(ek @ np.linalg.solve(est.P[sl, sl], ek)))
    return tuple(out)


class Observer:
    """IMU + pose source on the plant's true state, fused into the state the controllers
    get. ``log`` keeps (t, errors, NEES, 3-sigma of position/velocity/attitude) per step."""

    def __init__(self, period: float, seed: int, imu_spec=ICM42688P, mocap_spec=PRIMEX13,
                 gravity: float = 9.81, turn_on_bias: bool = True):
        self.sensors = SensorSuite(Imu(imu_spec, period, seed, turn_on_bias),
                                   Mocap(mocap_spec, period, seed))
        self.fusion = DelayedFusion(FilterSettings.from_specs(imu_spec, mocap_spec, gravity),
                                    period)
        self.log = []
        self._started = False

    def observe(self, t_ns: int, plant) -> VehicleState:
        if not self._started:
            self.sensors.reset(t_ns, plant)
            self.fusion.reset()
            self.log = []
            self._started = True
        imu, pose = self.sensors.measure(t_ns, plant)
        est = self.fusion.step(t_ns, imu.gyro, imu.accel,
                               None if pose is None else (pose.t_ns, pose.position, pose.quat))
        truth = plant.state()
        sd = np.sqrt(np.diag(est.P))
        self.log.append((t_ns * 1e-9, errors(est, truth), nees(est, truth), 3.0 * sd[0:9]))
        return state_of(est, truth.t)

    def restart(self) -> None:
        """The next :meth:`observe` starts a new episode."""
        self._started = False

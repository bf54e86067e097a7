"""The MPC's design parameters (MpcConfig), each a declared parameter of the ``controller``
node of quad_mpc, with its checks. Light (no solver): the graph's registry and preflight
read it without loading OSQP. ROS-free."""
from __future__ import annotations

from dataclasses import dataclass
import math

from quad_core.params import param


@dataclass
class MpcConfig:
    """Design parameters. Defaults are Table 1 (Ts 0.1 s, Np 6, Nu 5, P = Q = 5 I, R = 10 I)."""

    ts: float = param(0.1, "s, prediction sample time of the MPC model", 1e-4, 10.0)
    horizon: int = param(6, "Np, prediction horizon (steps)", 1, 200)
    control_horizon: int = param(5, "Nu <= Np, control horizon (steps)", 1, 200)
    q: tuple = param([5.0, 5.0, 5.0], "stage weights on roll, pitch, yaw errors (>= 0)")
    p: tuple = param([5.0, 5.0, 5.0], "terminal weights on roll, pitch, yaw errors (>= 0)")
    r: tuple = param([10.0, 10.0, 10.0], "input weights on U2, U3, U4 (> 0)")
    q_rate: tuple = param([0.0, 0.0, 0.0], "weights on the Euler rates (>= 0; 0 in the paper)")
    u_max: tuple = param([1.0, 1.0, 0.1], "N m, bounds on |U2|, |U3|, |U4| (> 0)")
    angle_max: float = param(math.radians(45.0), "rad, soft bound on |roll| and |pitch|",
                             0.01, 1.55)
    slack_weight: float = param(1.0e4, "penalty on violating angle_max", 1e-3, 1e9)
    discretization: str = param("euler", "euler (paper, eq. 35) or zoh (exact)")
    ixx: float = param(0.022, "kg m^2, model inertia", 1e-6, 100.0)
    iyy: float = param(0.022, "kg m^2, model inertia", 1e-6, 100.0)
    izz: float = param(0.0439, "kg m^2, model inertia", 1e-6, 100.0)
    rotor_inertia: float = param(1.38e-5, "kg m^2, Jr", 0.0, 1.0)
    eps: float = param(1.0e-5, "OSQP absolute and relative tolerance", 1e-10, 1.0)
    max_iter: int = param(4000, "OSQP iteration limit", 10, 1000000)
    condensed: bool = param(True, "answer from the condensed QP when no angle bound is "
                            "active (closed form, or OSQP on the 3 Nu inputs); "
                            "false: always the sparse slack QP")

    def validate(self) -> None:
        """Raise ValueError with the reason for the first inconsistent value."""
        def finite(name, v):
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        for name in ("ts", "angle_max", "slack_weight", "ixx", "iyy", "izz", "eps"):
            v = getattr(self, name)
            finite(name, v)
            if v <= 0.0:
                raise ValueError(f"{name} must be positive, got {v}")
        finite("rotor_inertia", self.rotor_inertia)
        if self.rotor_inertia < 0.0:
            raise ValueError("rotor_inertia must be >= 0")
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise ValueError(f"horizon (Np) must be an integer >= 1, got {self.horizon!r}")
        if not (isinstance(self.control_horizon, int) and 1 <= self.control_horizon):
            raise ValueError(f"control_horizon (Nu) must be an integer >= 1, "
                             f"got {self.control_horizon!r}")
        if self.control_horizon > self.horizon:
            raise ValueError(f"control_horizon Nu={self.control_horizon} must not exceed "
                             f"horizon Np={self.horizon}")
        for name, positive in (("q", False), ("p", False), ("q_rate", False), ("r", True),
                               ("u_max", True)):
            v = getattr(self, name)
            if len(v) != 3:
                raise ValueError(f"{name} needs 3 values, got {len(v)}")
            for x in v:
                finite(name, x)
                if x < 0.0 or (positive and x == 0.0):
                    raise ValueError(
                        f"{name} must be {'positive' if positive else 'non-negative'} "
                        f"(a weight matrix must be positive {'' if positive else 'semi-'}"
                        f"definite), got {tuple(v)}")
        if sum(self.q) + sum(self.p) == 0.0:
            raise ValueError("q and p are all zero: the MPC would not track anything")
        if self.discretization not in ("euler", "zoh"):
            raise ValueError(f"discretization must be 'euler' or 'zoh', "
                             f"got {self.discretization!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 10):
            raise ValueError("max_iter must be an integer >= 10")
        if type(self.condensed) is not bool:   # a ValueError, as for every other field
            raise ValueError(f"condensed must be true or false, got {self.condensed!r}")

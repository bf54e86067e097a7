"""The default (tuned) configuration, read from the packages' own params files, for tests
and benchmarks that compose the stack in one process without ROS."""
from __future__ import annotations

from pathlib import Path

import yaml

SRC = Path(__file__).resolve().parent.parent / "src"


def params(package: str, config: str = "tuned") -> dict:
    doc = yaml.safe_load((SRC / package / "config" / f"{config}.yaml").read_text())
    return doc["/**"]["ros__parameters"]


def tuned_gains() -> tuple:
    p = params("quad_backstepping")
    return tuple(float(p[f"k{i}"]) for i in range(1, 7))


def tuned_mpc():
    from quad_mpc.mpc import MpcConfig
    p = params("quad_mpc")
    return MpcConfig(ts=p["ts"], horizon=p["horizon"], control_horizon=p["control_horizon"],
                     q=tuple(p["q"]), p=tuple(p["p"]), r=tuple(p["r"]),
                     q_rate=tuple(p["q_rate"]), discretization=p["discretization"])

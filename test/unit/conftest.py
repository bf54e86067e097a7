"""Shared helpers for the ROS-free unit tests.

Puts the package source folders on sys.path so the suite also runs without PYTHONPATH.
The independent reference math the tests compare against is in reference_math.py.
"""
from __future__ import annotations

import os
import sys

# Tiny matrices (expm of 9x9 in the ZOH discretisation): a multithreaded BLAS only adds
# thread start-up/contention cost (measured ~40 ms vs 0.1 ms per expm on a loaded 2-core
# box). Must be set before numpy is first imported; an explicit setting still wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

_ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
for _pkg in ("quad_sim", "quad_trajectory", "quad_backstepping", "quad_mpc", "quad_ga_tuner"):
    _p = os.path.join(_ROOT, "src", _pkg)
    if _p not in sys.path:
        sys.path.insert(0, _p)
sys.path.insert(0, os.path.join(_ROOT, "test"))       # stack_config

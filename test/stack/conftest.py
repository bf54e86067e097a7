"""The stack composed in one process (quad_sim.inprocess), without ROS: the packages come
from the built workspace (./quad test sources it); stack_config reads their params files."""
from __future__ import annotations

import os
import sys

# Tiny matrices (expm of 9x9 in the ZOH discretisation): a multithreaded BLAS only adds
# thread start-up/contention cost. Must be set before numpy is first imported; an explicit
# setting still wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

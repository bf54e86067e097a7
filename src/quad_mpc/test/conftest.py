import os

# The MPC's matrices are tiny (expm of 9x9): a multithreaded BLAS only adds thread start-up
# and contention cost. Set before numpy is first imported; an explicit setting still wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

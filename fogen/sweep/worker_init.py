"""Start-up of a pool worker process: one BLAS/OpenMP thread per process.

Imports nothing heavy, so that it runs before numpy and scipy load in a spawned
worker: OpenBLAS reads OPENBLAS_NUM_THREADS when it loads, and with one thread per
core in every worker, N workers on N cores spin 2 N threads against each other
(measured: a controller build of Example 1 took 42 s instead of 1.8 s in each of
two workers on two cores). Dask's nanny sets the same variables for its workers
(distributed.nanny.pre-spawn-environ).
"""

from __future__ import annotations

import os

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_thread_per_worker() -> None:
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    try:                                  # libraries the main module already loaded
        from threadpoolctl import threadpool_limits
    except ImportError:
        return
    threadpool_limits(1)

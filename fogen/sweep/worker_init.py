"""Start-up of a pool worker process: it ends with its parent, and runs one BLAS/OpenMP
thread.

Imports nothing heavy, so that it runs before numpy and scipy load in a spawned
worker: OpenBLAS reads OPENBLAS_NUM_THREADS when it loads, and with one thread per
core in every worker, N workers on N cores spin 2 N threads against each other
(measured: a controller build of Example 1 took 42 s instead of 1.8 s in each of
two workers on two cores). Dask's nanny sets the same variables for its workers
(distributed.nanny.pre-spawn-environ).

A worker whose parent dies (`fogen sweep` killed with SIGKILL: no shutdown runs)
would otherwise wait for work forever, and with it multiprocessing's resource
tracker, which ends when the last holder of its pipe does. On Linux the kernel
sends the worker SIGTERM when its parent dies (prctl PR_SET_PDEATHSIG; the parent
is the thread that started the pool, the main thread in `fogen sweep`); elsewhere
a daemon thread checks the parent's pid every PARENT_POLL seconds.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
PR_SET_PDEATHSIG = 1               # linux/prctl.h
PARENT_POLL = 1.0                  # s, where prctl is not available


def start_worker(parent: int) -> None:
    """The pool's initializer: `parent` is the pid of the process that made the pool."""
    exit_with_parent(parent)
    one_thread_per_worker()


def exit_with_parent(parent: int) -> str:
    """End this process when `parent` dies; returns how ("prctl" or "watchdog")."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
        if armed:
            if os.getppid() != parent:       # the parent died before prctl took effect
                os._exit(1)
            return "prctl"
    threading.Thread(target=_watch, args=(parent,), name="fogen-parent-watch", daemon=True).start()
    return "watchdog"


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL)
    os._exit(1)


def one_thread_per_worker() -> None:
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    try:                                  # libraries the main module already loaded
        from threadpoolctl import threadpool_limits
    except ImportError:
        return
    threadpool_limits(1)

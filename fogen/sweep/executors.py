"""Where the cases run: in this process, a local process pool, or a Dask cluster.

    InlineExecutor()                  this process, one case after the other (tests, debugging)
    PoolExecutor(workers)             concurrent.futures process pool (spawned processes)
    DaskExecutor.local(workers)       dask.distributed LocalCluster on 127.0.0.1, one thread
                                      per worker process, no dashboard
    DaskExecutor.connect(address)     an existing cluster (tcp://HOST:PORT); its workers need
                                      fogen[sweep] of the same version and a C compiler

`imap(evaluator, cases, chunk)` submits the cases in chunks of `chunk` (one task each,
`fogen.sweep.evaluate.run_cases`) and yields Rows as tasks finish, in completion order.
Cases are grouped by the evaluator's design key before chunking, so a chunk needs one
controller build. A Dask worker that dies takes its tasks with it; the scheduler reruns
them elsewhere (distributed.scheduler.allowed-failures, default 3), and each task's
result reaches the client once. A dead pool process breaks the whole pool
(BrokenProcessPool): rows already received are kept and `--resume` continues.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import re
import uuid
from typing import Iterator, Sequence

from fogen.core.errors import FogenError, echo
from fogen.sweep.cases import Case
from fogen.sweep.evaluate import Row, run_cases
from fogen.sweep.worker_init import start_worker


#: what the HTTP servers of a --dask-local cluster serve (distributed.http.*): a health check
HTTP_ROUTES = ("distributed.http.health",)
#: what --scheduler takes: tcp:// or tls://, a host name, IPv4 or [IPv6] address, a port
SCHEDULER_ADDRESS = re.compile(r"(tcp|tls)://([A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\]):[0-9]{1,5}")


def chunks(evaluator, cases: Sequence[Case], chunk: int) -> list[list[Case]]:
    """The cases grouped by design key (first appearance order), then cut into chunks."""
    if chunk < 1:
        raise ValueError("chunk must be >= 1")
    groups: dict[str, list[Case]] = {}
    for case in cases:
        groups.setdefault(evaluator.design_key(case), []).append(case)
    out = []
    for group in groups.values():
        out.extend(group[k:k + chunk] for k in range(0, len(group), chunk))
    return out


class Executor:
    """Base: `name`, `workers`, `imap`, `close`; a context manager."""

    name = "executor"
    workers = 1

    def imap(self, evaluator, cases: Sequence[Case], chunk: int = 1) -> Iterator[Row]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class InlineExecutor(Executor):
    name = "inline"

    def imap(self, evaluator, cases, chunk=1):
        for part in chunks(evaluator, cases, chunk):
            yield from run_cases(evaluator, part)


class PoolExecutor(Executor):
    """A pool of `workers` spawned processes (spawn: no state inherited from the parent),
    each limited to one BLAS/OpenMP thread and ending when this process dies, however it
    dies (fogen/sweep/worker_init.py)."""

    def __init__(self, workers: int):
        if workers < 1:
            raise FogenError(f"--workers must be >= 1, got {workers}")
        self.workers = workers
        self.name = f"pool({workers})"
        self._pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                            initializer=start_worker, initargs=(os.getpid(),))

    def imap(self, evaluator, cases, chunk=1):
        futures = [self._pool.submit(run_cases, evaluator, part) for part in chunks(evaluator, cases, chunk)]
        try:
            for future in cf.as_completed(futures):
                try:
                    rows = future.result()
                except cf.process.BrokenProcessPool:
                    raise FogenError("a worker process of the pool died: the rows received so far are "
                                     "saved; rerun with --resume") from None
                yield from rows
        finally:
            for future in futures:
                future.cancel()

    def close(self):
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    """Tasks on a dask.distributed cluster through a Client."""

    def __init__(self, client, cluster=None, name: str = "dask"):
        self.client = client
        self.cluster = cluster
        self.name = name
        self._check_versions()

    @classmethod
    def local(cls, workers: int) -> DaskExecutor:
        """A LocalCluster of `workers` processes with one thread each, on the loopback only."""
        if workers < 1:
            raise FogenError(f"--dask-local must be >= 1, got {workers}")
        import dask
        from distributed import Client, LocalCluster

        try:
            # no dashboard: dashboard_address=None would still serve the scheduler's info pages on
            # :8787; its HTTP server goes to a free loopback port with the health check only
            with dask.config.set({"distributed.scheduler.http.routes": list(HTTP_ROUTES),
                                  "distributed.worker.http.routes": list(HTTP_ROUTES)}):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False},
                                       silence_logs=logging.CRITICAL)
        except (OSError, RuntimeError, TimeoutError) as exc:
            raise FogenError(f"cannot start a Dask LocalCluster of {workers} workers: {exc}") from None
        return cls(Client(cluster), cluster, name=f"dask-local({workers})")

    @classmethod
    def connect(cls, address: str, timeout: float = 30.0) -> DaskExecutor:
        if not SCHEDULER_ADDRESS.fullmatch(address):
            raise FogenError(f"--scheduler {echo(address, 80)}: expected a scheduler address "
                             "tcp://HOST:PORT (or tls://HOST:PORT)")
        from distributed import Client

        try:
            client = Client(address, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            raise FogenError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        return cls(client, None, name=f"dask({address})")

    @property
    def workers(self) -> int:
        return max(1, sum(w.get("nthreads", 1) for w in self.client.scheduler_info()["workers"].values()))

    def _check_versions(self) -> None:
        """Every worker must run the same fogen (rows must not depend on which worker ran them)."""
        from fogen import __version__

        versions = self.client.run(_fogen_version)
        other = {addr: v for addr, v in versions.items() if v != __version__}
        if other:
            addr, version = next(iter(other.items()))
            raise FogenError(f"Dask worker {addr} runs fogen {version}, this client {__version__}: "
                             "install the same version on every worker")

    def imap(self, evaluator, cases, chunk=1):
        from distributed import as_completed

        parts = chunks(evaluator, cases, chunk)
        batch = uuid.uuid4().hex[:8]          # task keys: unique per call, readable in the dashboard
        futures = [self.client.submit(run_cases, evaluator, part, pure=False,
                                      key=f"fogen-cases-{batch}-{k}-{part[0].hash[:12]}")
                   for k, part in enumerate(parts)]
        try:
            for future in as_completed(futures):
                rows = future.result()
                future.release()
                yield from rows
        finally:
            for future in futures:
                future.cancel()

    def close(self):
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def _fogen_version() -> str:
    from fogen import __version__

    return __version__


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def make_executor(workers: int | None = None, dask_local: int | None = None,
                  scheduler: str | None = None) -> Executor:
    """The executor the command-line options name (at most one of them; default: a pool)."""
    given = [o for o in (workers, dask_local, scheduler) if o is not None]
    if len(given) > 1:
        raise FogenError("give at most one of --workers, --dask-local and --scheduler")
    if scheduler is not None:
        return DaskExecutor.connect(scheduler)
    if dask_local is not None:
        return DaskExecutor.local(dask_local)
    return PoolExecutor(workers if workers is not None else default_workers())

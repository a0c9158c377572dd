"""Throughput of `fogen sweep` executors on Example 1 (40 s horizon, h = 0.01; by default the
deployable design examples/paper_second_order_sampled.yaml in the sampled loop, the sweep's
default mode), measured in one run so the ratios share the machine's load:

  - the load average (os.getloadavg) before and after: the machine may be shared
  - one run in this process (Evaluator.run: the emitted C simulation and the metrics)
  - a gain sweep (c, eta, D_max) against a plant sweep (theta, x0) in this process: runs/s
    and the controller builds the process holds (runtime gains: one build, no rebuild per gain)
  - runs/s on the process pool with 1 and 2 workers and on a 2-worker Dask LocalCluster
    (127.0.0.1), as ratios to the 1-worker pool
  - per-task overhead (scheduler + transfer + result handling) on the pool and on Dask:
    (wall time x workers - sum of the in-task run times) / tasks, and as a fraction of one run
  - Dask's task rate for no-op tasks (the scheduler's ceiling on tasks per second)
  - a Monte Carlo of --mc runs (theta, x0) on the 2-process pool in tasks of 8 runs, its wall
    time and the extrapolation to 1e4 runs (--mc 10000: the whole of it)
  - a projection for a 1e4-run Monte Carlo on 64 workers from these numbers

Workers are started and have built the controller before the clock starts (their
start-up and first build are reported separately). Timing only: nothing is asserted.

Run: python benchmarks/bench_sweep.py [--cases 96] [--chunk 1] [--mc 1000] [--spec S] [--mode sampled|joint] [--smoke]

--smoke: 1 s runs, 2 cases, the 1-worker executors only (the tests run it).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fogen.sweep.worker_init import one_thread_per_worker  # noqa: E402

one_thread_per_worker()          # this process too: one BLAS thread, as in every worker (before numpy loads)

from fogen.sweep.cases import Case  # noqa: E402
from fogen.sweep.evaluate import Evaluator, build_count  # noqa: E402
from fogen.sweep.executors import DaskExecutor, InlineExecutor, PoolExecutor  # noqa: E402
from fogen.sweep.sampling import Domain, sample  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "examples" / "paper_second_order_sampled.yaml"
T_END = 40.0


def cases_for(n: int, seed: int) -> list[Case]:
    """n Monte Carlo cases over theta and x0 (run-time inputs: one controller build)."""
    names = ["theta[0][0]", "theta[1][0]", "x0[0]", "x0[1]"]
    domains = [Domain("uniform", low=0.5, high=1.5), Domain("uniform", low=0.5, high=1.5),
               Domain("uniform", low=0.2, high=0.8), Domain("uniform", low=-0.8, high=-0.2)]
    return [Case.of(v) for v in sample(names, domains, "lhs", n, seed)]


def gain_cases_for(n: int, seed: int, d_max: bool) -> list[Case]:
    """n cases over gains (c_1, eta and, for a spec with D_max, D_max): one runtime-gain build."""
    names = ["c[0]", "eta"] + (["D_max"] if d_max else [])
    domains = [Domain("loguniform", low=10, high=40), Domain("loguniform", low=2, high=8)] + \
        ([Domain("loguniform", low=8, high=30)] if d_max else [])
    return [Case.of(v) for v in sample(names, domains, "lhs", n, seed)]


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} / {five:.2f} / {fifteen:.2f} (1 / 5 / 15 min) on {os.cpu_count()} CPUs"


def timed(executor, ev, cases, chunk):
    t0 = time.perf_counter()
    rows = list(executor.imap(ev, cases, chunk))
    wall = time.perf_counter() - t0
    assert len(rows) == len(cases)
    return wall, sum(r.seconds for r in rows)


def _noop(x):
    return x


def dask_task_rate(executor: DaskExecutor, tasks: int) -> float:
    """No-op tasks per second through the scheduler (submit all, gather all)."""
    client = executor.client
    client.gather(client.map(_noop, range(50), pure=False))        # warm
    t0 = time.perf_counter()
    futures = client.map(_noop, range(tasks), pure=False)
    client.gather(futures)
    return tasks / (time.perf_counter() - t0)


EXECUTORS = (("pool(1)", lambda: PoolExecutor(1), 1), ("pool(2)", lambda: PoolExecutor(2), 2),
             ("dask-local(1)", lambda: DaskExecutor.local(1), 1), ("dask-local(2)", lambda: DaskExecutor.local(2), 2))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=96, help="cases per measurement (default 96)")
    ap.add_argument("--chunk", type=int, default=1, help="cases per task (default 1)")
    ap.add_argument("--noop-tasks", type=int, default=2000)
    ap.add_argument("--mc", type=int, default=1000, help="runs of the Monte Carlo on pool(2) (default 1000)")
    ap.add_argument("--spec", default=str(SPEC))
    ap.add_argument("--mode", default="sampled", choices=("sampled", "joint"))
    ap.add_argument("--smoke", action="store_true",
                    help="runs of 1 s, 2 cases, the 1-worker executors only, the Monte Carlo on pool(1) "
                         "(the tests run this)")
    args = ap.parse_args(argv)
    t_end, small, workers_mc = (1.0, 2, 1) if args.smoke else (T_END, 24, 2)
    if args.smoke:
        args.cases, args.noop_tasks, args.mc = 2, 20, 4
    executors = [e for e in EXECUTORS if e[2] == 1 or not args.smoke]
    print(f"{args.spec}, mode {args.mode}, t_end {t_end:g} s; {load()}")
    ev = Evaluator(args.spec, t_end=t_end, metrics=("z1_last_quarter", "tv_u_rate", "sup_u", "sup_est", "diverged_at"),
                   mode=args.mode)

    t0 = time.perf_counter()
    ev.run(Case.of({}))
    build = time.perf_counter() - t0
    inline = [ev.run(c).seconds for c in cases_for(1 if args.smoke else 10, 99)]
    run = statistics.median(inline)
    print(f"first use in this process (derive + emit + compile or cache): {build:.2f} s")
    print(f"one {t_end:g} s, h = 0.01 run of Example 1 (Evaluator.run, in process): median {run * 1e3:.1f} ms "
          f"(min {min(inline) * 1e3:.1f}, max {max(inline) * 1e3:.1f}) over {len(inline)} runs")
    d_max = ev.spec().design.D_max is not None
    wall_p, _ = timed(InlineExecutor(), ev, cases_for(small, 5), 1)
    wall_g, _ = timed(InlineExecutor(), ev, gain_cases_for(small, 5, d_max), 1)
    print(f"in process, {small} runs each: plant sweep {small / wall_p:.2f} runs/s, gain sweep {small / wall_g:.2f} "
          f"runs/s (ratio {wall_p / wall_g:.2f}); controller builds held by this process: {build_count()}")

    results, rates = {}, {}
    wall, busy = timed(InlineExecutor(), ev, cases_for(args.cases, 1), args.chunk)
    results["inline"] = (1, wall, busy)
    for name, make, workers in executors:
        t0 = time.perf_counter()
        with make() as ex:
            list(ex.imap(ev, cases_for(2 * workers, 7), 1))          # start the workers, build the controller
            startup = time.perf_counter() - t0
            wall, busy = timed(ex, ev, cases_for(args.cases, 1), args.chunk)
            rate = dask_task_rate(ex, args.noop_tasks) if isinstance(ex, DaskExecutor) else None
        results[name] = (workers, wall, busy)
        print(f"{name:>14}: start + first build {startup:5.2f} s; {args.cases} runs in {wall:6.2f} s"
              + (f"; no-op task rate {rate:,.0f}/s" if rate else ""))
        if rate:
            rates[name] = rate

    base = args.cases / results["pool(1)"][1]
    tasks = -(-args.cases // args.chunk)
    print(f"\n{'executor':>14} {'runs/s':>8} {'vs pool(1)':>10} {'overhead/task':>14} {'/ one run':>10}")
    for name, (workers, wall, busy) in results.items():
        overhead = (wall * workers - busy) / tasks
        print(f"{name:>14} {args.cases / wall:8.2f} {args.cases / wall / base:10.2f} "
              f"{overhead * 1e3:11.1f} ms {overhead / run:10.1%}")

    # the Monte Carlo: args.mc runs on the 2-process pool, tasks of 8 runs
    mc_cases = cases_for(args.mc, 11)
    with PoolExecutor(workers_mc) as ex:
        list(ex.imap(ev, cases_for(2 * workers_mc, 7), 1))
        print(f"\nMonte Carlo, {args.mc} runs of {t_end:g} s (theta, x0) on pool({workers_mc}), tasks of 8; {load()}")
        wall_mc, busy_mc = timed(ex, ev, mc_cases, 8)
    print(f"  {wall_mc:.1f} s ({args.mc / wall_mc:.2f} runs/s, in-task {busy_mc / args.mc * 1e3:.1f} ms per run): "
          f"1e4 runs here ~ {wall_mc * 10_000 / args.mc / 60:.1f} min")

    # projection: 1e4 runs, 64 workers, chunk 1 and 8 (tasks of 8 runs), from the largest Dask cluster measured
    n_runs, workers = 10_000, 64
    dask = max(rates, key=lambda name: results[name][0])
    workers_d, wall_d, busy_d = results[dask]
    overhead = max(0.0, (wall_d * workers_d - busy_d) / tasks)
    per_run = busy_d / args.cases               # in-task run time on a Dask worker under this load
    print(f"\nprojection from {dask}, {n_runs} runs of {t_end:g} s on {workers} workers (per run {per_run * 1e3:.1f} ms, "
          f"overhead {overhead * 1e3:.1f} ms per task, scheduler ceiling {rates[dask]:,.0f} tasks/s):")
    for chunk in (1, 8):
        compute = n_runs * (per_run + overhead / chunk) / workers
        scheduler = (n_runs / chunk) / rates[dask]
        print(f"  chunk {chunk}: compute-bound {compute:6.1f} s, scheduler-bound {scheduler:6.1f} s -> "
              f"~{max(compute, scheduler):.0f} s plus worker start-up and one build per worker "
              f"(~{build:.0f} s here); one core serially: {n_runs * run / 60:.1f} min")
    print(f"\n{load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

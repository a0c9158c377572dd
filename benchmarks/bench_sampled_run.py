"""Sampled runs in process (issue 21 item 2: "a sampled run in milliseconds"): the sampled
driver (fogen/simulation/sampled.py) against the per-chunk Python loop it replaced
(tests/support/sampled_reference.py, the driver of commit d71b9d7, kept as the reference the
tests compare it with bit for bit), both measured in the same run:

  - Example 1 (examples/paper_second_order_sampled.yaml, 40 s at h = 0.01, what
    `fogen simulate --mode sampled` runs): simulate() warm (the library compiled and loaded,
    the signals built), samples or nodes logged, --dr on-target, against the C loop alone
    (<name>_smp_init and one <name>_smp_run over every sample into a preallocated log: the
    floor of a run) and the loop before;
  - every bundled example with a sampled build, at its own t_end: the driver before and now,
    warm (median of --repeat runs) and the first run in the process (every in-process cache
    cleared first; the compiled library stays in the compile cache), and whether the two
    give the same result bit for bit;
  - the sweep's per-case time (Evaluator.run: the case's spec through the reader again, its
    model, the run, the metrics) for plant cases (theta, x0) and gain cases (c_1, eta, D_max),
    over --cases cases each: what a run costs next to the rest of a case.

Timing only: nothing is asserted (tests/test_sampled_fast_path.py checks the results).
Times are the median (and min) over --repeat runs.

Run: python benchmarks/bench_sampled_run.py [--repeat 10] [--cases 20] [--t-end 40] [--smoke]

--smoke: a 2 s horizon, 3 repeats, 4 cases, Example 1 and first_order only (the tests run it).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path
from types import SimpleNamespace

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))         # support.sampled_reference: the loop before

import numpy as np  # noqa: E402
import sympy as sp  # noqa: E402

import fogen  # noqa: E402
from fogen.frontend.spec import load_spec, simulation_overrides  # noqa: E402
from fogen.simulation import sampled  # noqa: E402
from fogen.core.errors import FogenError  # noqa: E402
from fogen.simulation import simulate as simulate_module  # noqa: E402
from fogen.simulation.simulate import DIVERGENCE_BOUND, _start, gain_vector, reference_values, simulate  # noqa: E402

SPEC = ROOT / "examples" / "paper_second_order_sampled.yaml"
SMOKE_EXAMPLES = ("paper_second_order_sampled.yaml", "first_order.yaml")


def timed(fn, repeat: int) -> tuple[float, float]:
    """(median, min) seconds of fn() over `repeat` calls."""
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out), min(out)


def c_loop(ctrl, code, t_end: float):
    """smp_init + one smp_run over every sample, inputs prepared before: the C alone."""
    m = ctrl.model
    S = int(code.manifest.substeps)
    lib = sampled.library(code)
    ref, dist = sampled.signals(ctrl)
    n_samples = int(np.floor(t_end / m.h * (1 + 1e-12)))
    times = np.zeros(n_samples * S + 1)
    lib.smp_times(len(times), times)
    refs = np.ascontiguousarray(np.column_stack(reference_values(ref, times[::S])))
    dists = np.ascontiguousarray(dist(times))
    x0, est0, theta = _start(ctrl, lib.dtype)
    log = np.zeros((n_samples * S, code.sizes["SMP_LOG"]))
    gains = lib.as_array(code.manifest.gain_defaults()) if code.manifest.gains else None
    smp = lib.struct("smp")

    def run():
        lib.smp_init(smp, x0, est0, theta, float(refs[0, 0]), float(refs[0, 1]), float(dists[0]), 1, None, 0.0,
                     *(() if gains is None else (gains,)))
        return lib.smp_run(smp, n_samples, refs[1:], dists[1:], None, log, DIVERGENCE_BOUND)

    return run


def sweep_per_case(t_end: float, count: int) -> list[tuple[str, float, float]]:
    """Evaluator.run per case: (kind, median, min) for plant cases and gain cases."""
    from bench_sweep import cases_for, gain_cases_for

    from fogen.sweep.cases import Case
    from fogen.sweep.evaluate import Evaluator

    ev = Evaluator(SPEC, t_end=t_end, metrics=("z1_last_quarter", "tv_u_rate", "sup_u", "sup_est", "diverged_at"))
    ev.run(Case.of({}))                          # the build, once per process
    out = []
    for kind, cases in (("plant (theta, x0)", cases_for(count, 1)),
                        ("gains (c_1, eta, D_max)", gain_cases_for(count, 1, True))):
        seconds = []
        for case in cases:
            t0 = time.perf_counter()
            row = ev.run(case)
            seconds.append(time.perf_counter() - t0)
            assert row.status != "error", row.message
        out.append((kind, statistics.median(seconds), min(seconds)))
    return out


def clear_caches() -> None:
    """Every in-process cache a sampled run fills (the first run of a process, compile cache aside)."""
    sampled.clear_caches()
    simulate_module._REFERENCE_CACHE.clear()
    simulate_module._MAPPED.clear()


def same(a, b) -> bool:
    """Two results equal bit for bit (NaN where NaN), statuses and notes too."""
    return (a.columns == b.columns and np.array_equal(a.data, b.data, equal_nan=True)
            and np.array_equal(a.status, b.status) and a.notes == b.notes and a.stopped == b.stopped
            and a.step_errors == b.step_errors)


def examples(smoke: bool, t_end: float | None):
    """(file name, derivation, code, horizon) of every bundled example with a sampled build."""
    for path in sorted((ROOT / "examples").glob("*.yaml")):
        if smoke and path.name not in SMOKE_EXAMPLES:
            continue
        try:
            spec = load_spec(path)
        except FogenError:                       # a tuning space or a sweep config, not a spec
            continue
        if t_end is not None:
            spec = simulation_overrides(spec, t_end=sp.Rational(repr(t_end)))
        b = fogen.build(spec)                    # the emitted files (the emitted-code cache's when warm)
        ctrl, code = SimpleNamespace(model=b.model), b.emitted      # what simulate(Build) hands the driver
        if ctrl.model.simulation is None or code.manifest is None or code.manifest.h is None:
            continue
        yield path.name, ctrl, code, float(ctrl.model.simulation.t_end)


def per_example(smoke: bool, t_end: float | None, repeat: int) -> list[tuple]:
    """Per example and log: rows, before and now warm (median ms), their first runs (ms), same."""
    from support.sampled_reference import run_sampled_reference

    out = []
    for name, ctrl, code, horizon in examples(smoke, t_end):
        g = gain_vector(code)
        for samples_only in (True, False):
            args = (ctrl, code, horizon, False, False, g, samples_only, False)
            sampled.run_sampled(*args)           # the library into the compile cache (no gcc in "first")
            first = {}
            for who, fn in (("before", run_sampled_reference), ("now", sampled.run_sampled)):
                clear_caches()
                t0 = time.perf_counter()
                fn(*args)
                first[who] = time.perf_counter() - t0
            old, new = run_sampled_reference(*args), sampled.run_sampled(*args)
            before, _ = timed(lambda: run_sampled_reference(*args), repeat)
            now, _ = timed(lambda: sampled.run_sampled(*args), repeat)
            out.append((name, horizon, "samples" if samples_only else "nodes", len(new.data), before, now,
                        first["before"], first["now"], same(new, old)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=10, help="runs per measurement (default 10)")
    ap.add_argument("--cases", type=int, default=20, help="sweep cases per kind (default 20)")
    ap.add_argument("--t-end", type=float, default=40.0, help="Example 1's horizon in s (default 40)")
    ap.add_argument("--smoke", action="store_true",
                    help="a 2 s horizon, 3 repeats, 4 cases, two examples (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.repeat, args.cases, args.t_end = 3, 4, 2.0
    from support.sampled_reference import run_sampled_reference

    spec = simulation_overrides(load_spec(SPEC), t_end=sp.Rational(repr(args.t_end)))
    b = fogen.build(spec)
    ctrl, code = SimpleNamespace(model=b.model), b.emitted
    one, five, fifteen = os.getloadavg()
    print(f"{SPEC.relative_to(ROOT)}, {args.t_end:g} s at h = {float(ctrl.model.h):g}, substeps "
          f"{code.manifest.substeps}; median (min) of {args.repeat} runs; load average {one:.2f} / {five:.2f} / "
          f"{fifteen:.2f} on {os.cpu_count()} CPUs\n")
    runs = {
        "the C loop alone (smp_init + one smp_run)": c_loop(ctrl, code, args.t_end),
        "simulate, log samples (fogen simulate --mode sampled)":
            lambda: simulate(b, mode="sampled", samples_only=True, progress=False),
        "simulate, log samples, --dr on-target":
            lambda: simulate(b, mode="sampled", samples_only=True, progress=False, dr="on-target"),
        "simulate, log nodes (--log nodes)": lambda: simulate(b, mode="sampled", progress=False),
        "before: the per-chunk loop, log samples":
            lambda: run_sampled_reference(ctrl, code, args.t_end, False, False, None, True),
        "before: the per-chunk loop, log nodes":
            lambda: run_sampled_reference(ctrl, code, args.t_end, False, False, None, False),
    }
    for fn in runs.values():                     # warm: the library, the signals, the maps
        fn()
    base = None
    print(f"| {'what':<56} | {'median ms':>9} | {'min ms':>7} | {'/ C loop':>8} |")
    print(f"|{'-' * 58}|{'-' * 11}|{'-' * 9}|{'-' * 10}|")
    for name, fn in runs.items():
        median, low = timed(fn, args.repeat)
        base = base or median
        print(f"| {name:<56} | {median * 1e3:9.2f} | {low * 1e3:7.2f} | {median / base:8.2f} |")

    print(f"\nThe driver before (the per-chunk loop) and now, per bundled example at its own t_end"
          f"{' (smoke: ' + format(args.t_end, 'g') + ' s)' if args.smoke else ''}: warm = median of {args.repeat} "
          "runs; first = the first run of the process (in-process caches cleared; D^alpha r at the logged nodes "
          "dominates it); same = bit-identical results:\n")
    print("| example | t_end s | log | rows | before ms | now ms | before / now | first before ms | first now ms "
          "| same |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, horizon, log, rows, before, now, f_before, f_now, ok in per_example(
            args.smoke, args.t_end if args.smoke else None, args.repeat):
        print(f"| {name} | {horizon:g} | {log} | {rows} | {before * 1e3:.2f} | {now * 1e3:.2f} | "
              f"{before / now:.1f} | {f_before * 1e3:.0f} | {f_now * 1e3:.0f} | {'yes' if ok else 'NO'} |")

    print(f"\nThe sweep's Evaluator.run per case ({args.cases} cases each, {args.t_end:g} s, one runtime-gain "
          "build; each case's spec is read and validated again, then run, logging every node):\n")
    print(f"| {'cases':<28} | {'median ms':>9} | {'min ms':>7} |")
    print(f"|{'-' * 30}|{'-' * 11}|{'-' * 9}|")
    for kind, median, low in sweep_per_case(args.t_end, args.cases):
        print(f"| {kind:<28} | {median * 1e3:9.2f} | {low * 1e3:7.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

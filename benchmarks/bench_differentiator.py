#!/usr/bin/env python3
"""Benchmark of the fixed-memory Caputo differentiator (prints markdown tables; not a test).

References r(t), sampled at t_k = k h, alpha in {0.5, 0.95, 0.98}, h in {0.01, 0.001}:
    sin(0.5 t)            on [0, 100]
    1 + t - 0.1 t^2       on [0, 10]
    U(t - 15)             on [0, 30]   (unit step, jump on a sample)
Methods, every one fed the same samples:
    fixed-C    the generated C (double; ctypes, loop in C), scheme designed for the run length
    fixed-C/f  the same with float samples, output and history (hist = float)
    full-L1    full-memory L1 in Python/numpy: one dot product over the whole history per sample
Errors are against the exact Caputo derivative (fogen.fractional.caputo, closed forms).
ns/step: C best of --repeat runs over 10^6 samples (its cost per sample is fixed), full-L1 best
of 3 runs over the N samples of the row (its cost per sample grows with N); both in the same run.

    python benchmarks/bench_differentiator.py [--repeat 5] [--tol 1e-9] [--smoke]

--smoke: alpha 0.5 and h = 0.01 only, one repeat (the tests run it).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np
import sympy as sp

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tests"))

from support.c_differentiator import CDifferentiator  # noqa: E402
from fogen.core.symbols import TIME as t, unit_step  # noqa: E402
from fogen.fractional.caputo import reference_signal  # noqa: E402
from fogen.fractional.differentiator import design_differentiator, l1_full_memory  # noqa: E402

ALPHAS = (0.5, 0.95, 0.98)
STEPS = (0.01, 0.001)
JUMP = 15.0
TIMED_SAMPLES = 1_000_000
SMOOTH = (("sin(0.5 t)", sp.sin(t / 2), 100.0), ("1 + t - 0.1 t^2", 1 + t - sp.Rational(1, 10) * t ** 2, 10.0))


def best_time(fn, repeat):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure(expr, alpha, h, T, repeat, tol):
    n = int(round(T / h))
    tt = np.arange(n + 1) * h
    ref = reference_signal(expr, alpha)
    r = ref.value(tt)
    s = design_differentiator(alpha, h, T, tol)
    c = CDifferentiator(s)
    cf = CDifferentiator(s, "float", "float")
    out, flags, _ = c.run(r)
    out_f, _, _ = cf.run(r)
    r_time = np.resize(r, max(n, TIMED_SAMPLES) + 1)        # cost per sample does not depend on n
    ns_c = best_time(lambda: c.run(r_time, store=False), repeat) / (r_time.size - 1) * 1e9
    full = l1_full_memory(alpha, h, r)
    ns_full = best_time(lambda: l1_full_memory(alpha, h, r), 3) / n * 1e9
    ex = ref.caputo(tt[1:])
    return dict(s=s, n=n, tt=tt[1:], out=out, out_f=out_f.astype(float), full=full, ex=ex,
                ns_c=ns_c, ns_full=ns_full, beyond=bool(flags.any()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--smoke", action="store_true", help="alpha 0.5, h = 0.01, one repeat (the tests run this)")
    args = ap.parse_args(argv)
    alphas, steps = ((0.5,), (0.01,)) if args.smoke else (ALPHAS, STEPS)
    if args.smoke:
        args.repeat = 1

    print(f"# Caputo differentiator: fixed-memory L1 (window K = 4 + SOE modes), tol = {args.tol:g}\n")
    print("## Smooth references: max |error| over the run\n")
    print("| r(t) | alpha | h | N | values/ref (K+M+1) | max err C double | max err C float | "
          "max \\|fixed - full L1\\| | C ns/step | full-L1 Python ns/step | full / C |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, expr, T in SMOOTH:
        for alpha in alphas:
            for h in steps:
                m = measure(expr, alpha, h, T, args.repeat, args.tol)
                s = m["s"]
                print(f"| {name} on [0, {T:g}] | {alpha} | {h} | {m['n']} | {s.memory_per_state} "
                      f"| {np.abs(m['out'] - m['ex']).max():.2e} | {np.abs(m['out_f'] - m['ex']).max():.2e} "
                      f"| {np.abs(m['out'] - m['full']).max():.1e} | {m['ns_c']:.0f} | {m['ns_full']:.0f} "
                      f"| {m['ns_full'] / m['ns_c']:.0f} |", flush=True)

    print(f"\n## Step reference r = U(t - {JUMP:g}) on [0, 30] (jump on the sample t0 = {JUMP:g})\n")
    print("The exact derivative is 0 before t0, singular at t0+ and (t - t0)^-alpha/Gamma(1-alpha) after; "
          "the L1 output at t0 is h^-alpha/Gamma(2-alpha). 'rel' = error / exact value; "
          "predicted rel at t0 + 10 h: alpha/20 - alpha(1+alpha)/600 <= rel <= alpha/20.\n")
    print("| alpha | h | N | values/ref | max err t < t0 | output at t0 (exact 0-/+inf) | err at t0 + h (rel) "
          "| max err t >= t0 + 10h | rel at t0 + 10h | max err C float, t >= t0 + 10h "
          "| C ns/step | full-L1 ns/step | full / C |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for alpha in alphas:
        for h in steps:
            m = measure(unit_step(t - JUMP), alpha, h, 30.0, args.repeat, args.tol)
            k0 = int(round(JUMP / h))
            tt = m["tt"]
            assert tt[k0 - 1] == JUMP, "the jump must fall on a sample"
            i0 = k0 - 1                                   # output index of the jump sample
            err = np.abs(m["out"] - m["ex"])
            err_f = np.abs(m["out_f"] - m["ex"])
            before = err[:i0].max()
            e1 = err[i0 + 1]
            away = slice(i0 + 10, None)
            e10 = err[i0 + 10]
            print(f"| {alpha} | {h} | {m['n']} | {m['s'].memory_per_state} | {before:.1e} "
                  f"| {m['out'][i0]:.4g} | {e1:.3g} ({e1 / m['ex'][i0 + 1]:.3f}) "
                  f"| {err[away].max():.3g} | {e10 / m['ex'][i0 + 10]:.4f} | {err_f[away].max():.3g} "
                  f"| {m['ns_c']:.0f} | {m['ns_full']:.0f} | {m['ns_full'] / m['ns_c']:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

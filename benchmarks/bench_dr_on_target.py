#!/usr/bin/env python3
"""Closed-loop effect of computing D^alpha r on the target (prints a markdown table; not a test).

Example 1 tracking r = sin(0.5 t) (examples/paper_second_order_tracking.yaml: the paper's
design) and the same plant with the deployable preset (examples/paper_second_order_sampled.yaml),
sampled mode (the shipped <name>_step every h = 0.01, u held, plant on h/10), 40 s, once with
the exact D^alpha r (closed form) and once with dr = "on-target" (<name>_ref_step on the
samples of r, as firmware computes it). Columns: max |dr_exact - dr_on_target| over the
samples, last-quarter max and mean |z1|, last-quarter TV(u)/s (fogen.simulation.metrics),
max |u_exact - u_on_target| and max |z1_exact - z1_on_target| over the run.
First, the emitted <name>_ref_step of that build (its scheme: the spec's horizon and tol)
against the exact Caputo derivative (fogen.fractional.caputo) on the references of
benchmarks/bench_differentiator.py.

    python benchmarks/bench_dr_on_target.py [--t-end 40] [--smoke]

--smoke: the paper design's run only, 1 s (the tests run it).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import sympy as sp

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

from fogen.codegen.binding import open_library  # noqa: E402
from fogen.codegen.pipeline import Build  # noqa: E402
from fogen.core.symbols import TIME, unit_step  # noqa: E402
from fogen.fractional.caputo import reference_signal  # noqa: E402
from fogen.frontend.spec import load_spec, simulation_overrides  # noqa: E402
from fogen.simulation.metrics import last_quarter, max_abs, total_variation_rate  # noqa: E402
from fogen.simulation.simulate import simulate  # noqa: E402

HEAD = ("| run | dr | max \\|dr - dr_exact\\| at the samples | last-quarter max \\|z1\\| | last-quarter mean "
        "\\|z1\\| | last-quarter TV(u)/s | max \\|u - u_exact\\| | max \\|z1 - z1_exact\\| |\n"
        "|---|---|---|---|---|---|---|---|")
SPECS = (("Example 1 tracking, paper design", "paper_second_order_tracking.yaml"),
         ("Example 1 tracking, preset sampled", "paper_second_order_sampled.yaml"))


REFERENCES = (("sin(0.5 t)", sp.sin(TIME / 2), 100.0, None),
              ("1 + t - 0.1 t^2", 1 + TIME - sp.Rational(1, 10) * TIME ** 2, 10.0, None),
              ("U(t - 15)", unit_step(TIME - 15), 30.0, 15.0))


def ref_step_errors(code) -> None:
    """max |<name>_ref_step - exact D^alpha r| over the samples t_k > 0 (a jump: before it,
    and from 10 samples after it)."""
    lib = open_library(code)
    m = code.manifest
    print(f"## {code.name}_ref_step (alpha = {m.alpha:g}, h = {m.h:g}, window {m.sizes['REF_WINDOW']}, "
          f"{m.sizes['REF_MODES']} modes) vs the exact D^alpha r\n")
    print("| r(t) | samples | max \\|error\\| | where |")
    print("|---|---|---|---|")
    for label, expr, T, jump in REFERENCES:
        n = int(round(T / m.h))
        t = np.arange(n + 1) * m.h
        ref = reference_signal(expr, m.alpha)
        r = ref.value(t)
        state = lib.struct("ref")
        lib.ref_init(state, float(r[0]))
        got = np.array([lib.ref_step(state, float(v)) for v in r[1:]])
        err = np.abs(got - ref.caputo(t[1:]))
        if jump is None:
            print(f"| {label} on [0, {T:g}] | {n} | {np.max(err):.2e} | all t_k > 0 |")
        else:
            tk = t[1:]
            before, after = err[tk < jump - 1e-9], err[tk >= jump + 10 * m.h - 1e-9]
            print(f"| {label} on [0, {T:g}] | {n} | {np.max(before):.1e} / {np.max(after):.3g} | "
                  f"t < {jump:g} / t >= {jump:g} + 10 h |")
    print()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--t-end", type=float, default=40.0)
    ap.add_argument("--smoke", action="store_true", help="the paper design's run only, 1 s (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.t_end = 1.0
    for label, file in SPECS[:1] if args.smoke else SPECS:
        spec = simulation_overrides(load_spec(os.path.join(ROOT, "examples", file)), t_end=args.t_end)
        b = Build(spec)
        ctrl, code = b.derivation, b.code
        if file == SPECS[0][1]:
            ref_step_errors(code)
            print(f"## D^alpha r exact vs on-target: sampled mode, h = 0.01, {args.t_end:g} s\n")
            print(HEAD)
        runs = {dr: simulate(ctrl, code, mode="sampled", dr=dr, progress=False) for dr in ("exact", "on-target")}
        S = code.manifest.substeps
        ex = runs["exact"]
        for dr, res in runs.items():
            t, z1, u = res.t, res.column("z1"), res.column("u")
            lq = last_quarter(t)
            n = min(len(t), len(ex.t))
            ddr = np.max(np.abs(res.column("dr")[:n:S] - ex.column("dr")[:n:S]))
            du = np.max(np.abs(u[:n] - ex.column("u")[:n]))
            dz = np.max(np.abs(z1[:n] - ex.column("z1")[:n]))
            stop = f" (stopped: {res.stopped})" if res.stopped else ""
            print(f"| {label}{stop} | {dr} | {ddr:.2e} | {max_abs(z1, lq):.3e} | {np.mean(np.abs(z1[lq])):.3e} "
                  f"| {total_variation_rate(t[lq], u[lq]):.4g} | {du:.3g} | {dz:.3g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Benchmark of the fractional integrator (prints tables; not a test).

Problem: D^a y = -y, y(0) = 1 (exact: Mittag-Leffler E_a(-t^a)), h = 0.01,
N = 10^3 .. 10^6 steps (t up to N h).  Methods:

  fixed-C     the generated C fixed-memory integrator (ctypes, loop in C),
              one scheme designed for the largest horizon, graded start-up
  fixed-C/pl  the same with graded start-up off (every node at k h)
  full-ref    full-memory reference of the same scheme (Python/numpy,
              O(N log^2 N) online convolution): deviation of fixed-C from it
  ABM         Diethelm-Ford-Freed PECE, full memory (Python/numpy)
  GL-short    Grunwald-Letnikov, short memory with as many values per state
              as fixed-C (Python loop)
  pycaputo    PECE and Trapezoidal from pycaputo (outside peer, O(N^2)),
              N <= 16,000 by default, up to 64,000 with --peer

Every ratio is against fixed-C measured in the same run.  Run:
    python benchmarks/bench_integrator.py [--alpha 0.5] [--peer] [--nmax 1000000] [--smoke]

--smoke: N = 1000 only, pycaputo included (the tests run it).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))   # support.c_integrator

from pymittagleffler import mittag_leffler  # noqa: E402

from fogen.fractional.abm import AdamsBashforthMoulton  # noqa: E402
from support.c_integrator import CIntegrator  # noqa: E402
from fogen.fractional.fixed_memory import design_scheme  # noqa: E402
from fogen.fractional.grunwald import GrunwaldLetnikov  # noqa: E402
from fogen.fractional.product_integration import FullMemoryPECE  # noqa: E402

H = 0.01


def lin(t, y):
    return -y


def exact(t, a):
    return mittag_leffler(-(np.asarray(t) ** a), a, 1.0).real


def errors(t, y, a):
    e = np.abs(np.ravel(y) - exact(t, a))
    late = e[t >= 1.0]
    return e.max(), (late.max() if late.size else float("nan")), e[-1]


def best_time(fn, repeat):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def pycaputo_run(kind, a, n):
    from pycaputo.controller import make_fixed_controller
    from pycaputo.derivatives import CaputoDerivative
    from pycaputo.events import StepCompleted
    from pycaputo.fode import caputo
    from pycaputo.stepping import evolve

    ctrl = make_fixed_controller(H, tstart=0.0, tfinal=n * H)
    y0 = (np.array([1.0]),)
    if kind == "PECE":
        m = caputo.PECE(ds=(CaputoDerivative(a),), control=ctrl, source=lin, y0=y0,
                        corrector_iterations=1)
    else:
        m = caputo.Trapezoidal(ds=(CaputoDerivative(a),), control=ctrl, source=lin, y0=y0,
                               source_jac=lambda t, y: -np.eye(1))
    ts, ys = [], []
    t0 = time.perf_counter()
    for ev in evolve(m, dtinit=H):
        if isinstance(ev, StepCompleted):
            ts.append(ev.t)
            ys.append(float(np.ravel(ev.y)[0]))
    dt = time.perf_counter() - t0
    return np.array(ts[1:]), np.array(ys[1:]), dt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--alpha", type=float, default=0.5)
    ap.add_argument("--nmax", type=int, default=1_000_000)
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--peer", action="store_true", help="pycaputo up to N = 64,000 (slow: O(N^2))")
    ap.add_argument("--no-pycaputo", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="N = 1000 only (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.nmax = 1_000
    a = args.alpha
    Ns = [n for n in (1_000, 10_000, 100_000, 1_000_000) if n <= args.nmax]
    peer_Ns = [n for n in (1_000, 4_000, 16_000, 64_000)
               if n <= (64_000 if args.peer else 16_000) and (n <= args.nmax or not args.smoke)]

    t0 = time.perf_counter()
    s = design_scheme(a, H, max(Ns) * H, args.tol)
    t_design = time.perf_counter() - t0
    mem = s.memory_per_state
    print(f"# fractional integrator benchmark: D^a y = -y, y0 = 1, alpha = {a}, h = {H}")
    print(f"scheme: window K = {s.K}, modes M = {s.M}, memory/state = {mem} doubles, "
          f"kernel rel. err = {s.kernel_rel_err:.2e} (tol {s.tol:.0e}), design horizon = {s.horizon:g}, "
          f"valid to t = {s.valid_horizon:.4g}, design time = {t_design:.2f} s")

    ci = CIntegrator(s, 1)
    rows = []          # (N, method, mem, time, ns/step, err_all, err_late, err_end, dev)
    fixed = {}
    for n in Ns:
        T = n * H
        rep = 5 if n <= 100_000 else 3
        dt = best_time(lambda: ci.run(0, [1.0], [1.0], T, graded=True, store=False), rep)
        t, y, _ = ci.run(0, [1.0], [1.0], T, graded=True)
        ea = errors(t, y, a)
        tp, yp, _ = ci.run(0, [1.0], [1.0], T, graded=False)
        ep = errors(tp, yp, a)
        dtp = best_time(lambda: ci.run(0, [1.0], [1.0], T, graded=False, store=False), rep)
        # full-memory reference of the same scheme (both start-ups)
        t1 = time.perf_counter()
        ref = FullMemoryPECE(a, H, tau=s.graded.tau).solve(lin, 1.0, n)
        tr, yr = ref.t, ref.y
        dt_ref = time.perf_counter() - t1
        dev = np.abs(y[:, 0] - yr[1:, 0]).max()
        yr_p = FullMemoryPECE(a, H, tau=s.plain.tau).solve(lin, 1.0, n).y
        dev_p = np.abs(yp[:, 0] - yr_p[1:, 0]).max()
        fixed[n] = dict(time=dt, ns=dt / len(t) * 1e9, err=ea, dev=dev)
        rows.append((n, "fixed-C", mem, dt, dt / len(t) * 1e9, *ea, dev))
        rows.append((n, "fixed-C/pl", mem, dtp, dtp / len(tp) * 1e9, *ep, dev_p))
        rows.append((n, "full-ref", n + 17, dt_ref, dt_ref / len(tr) * 1e9, *errors(tr[1:], yr[1:], a), 0.0))
        t1 = time.perf_counter()
        abm = AdamsBashforthMoulton(a, H).solve(lin, 1.0, n)
        ta, ya = abm.t, abm.y
        dt_abm = time.perf_counter() - t1
        rows.append((n, "ABM", n + 1, dt_abm, dt_abm / n * 1e9, *errors(ta[1:], ya[1:], a), float("nan")))
        t1 = time.perf_counter()
        gl = GrunwaldLetnikov(a, H, memory_steps=mem).solve(lin, 1.0, n)
        tg, yg = gl.t, gl.y
        dt_gl = time.perf_counter() - t1
        rows.append((n, f"GL-short{mem}", mem, dt_gl, dt_gl / n * 1e9, *errors(tg[1:], yg[1:], a), float("nan")))
        print(f"  N = {n}: done", file=sys.stderr, flush=True)

    peer = {}
    if not args.no_pycaputo:
        try:
            import pycaputo  # noqa: F401
        except ImportError:
            print("pycaputo not installed: peer comparison skipped")
        else:
            for n in peer_Ns:
                T = n * H
                dtf = best_time(lambda: ci.run(0, [1.0], [1.0], T, graded=True, store=False), 5)
                t, y, _ = ci.run(0, [1.0], [1.0], T, graded=True)
                ef = errors(t, y, a)
                tp, yp, _ = ci.run(0, [1.0], [1.0], T, graded=False)
                efp = errors(tp, yp, a)
                peer[n] = dict(time=dtf, err=ef, err_plain=efp)
                for kind in ("PECE", "Trapezoidal"):
                    tt, yy, dtk = pycaputo_run(kind, a, n)
                    ek = errors(tt, yy, a)
                    peer[n][kind] = (dtk, ek)
                    rows.append((n, f"pycaputo-{kind}", n + 1, dtk, dtk / n * 1e9, *ek, float("nan")))
                print(f"  pycaputo N = {n}: done", file=sys.stderr, flush=True)

    hdr = ("N", "method", "mem/state", "time [s]", "ns/step", "max err", "err t>=1", "err t_end", "dev vs full")
    print()
    print("## Error vs memory vs time (dim = 1)")
    print()
    print("| " + " | ".join(hdr) + " |")
    print("|" + "|".join("---" for _ in hdr) + "|")
    for r in sorted(rows, key=lambda r: (r[0], r[1])):
        n, name, m, dt, ns, e1, e2, e3, dv = r
        dvs = "-" if not np.isfinite(dv) else f"{dv:.1e}"
        print(f"| {n} | {name} | {m} | {dt:.4g} | {ns:.4g} | {e1:.2e} | {e2:.2e} | {e3:.2e} | {dvs} |")

    print()
    print("## Ratios against fixed-C (same run)")
    print()
    print("| N | GL-short max err / fixed | GL-short err t>=1 / fixed | GL-short err t_end / fixed |")
    print("|---|---|---|---|")
    for r in rows:
        if r[1].startswith("GL-short"):
            f = fixed[r[0]]["err"]
            print(f"| {r[0]} | {r[5] / f[0]:.3g} | {r[6] / f[1]:.3g} | {r[7] / f[2]:.3g} |")
    if peer:
        print()
        print("| N | pycaputo method | time / fixed-C time | its max err | fixed-C max err (graded / plain) |")
        print("|---|---|---|---|---|")
        for n, d in peer.items():
            for kind in ("PECE", "Trapezoidal"):
                dtk, ek = d[kind]
                print(f"| {n} | {kind} | {dtk / d['time']:.4g} | {ek[0]:.2e} | {d['err'][0]:.2e} / {d['err_plain'][0]:.2e} |")
    if 10_000 in fixed and 1_000_000 in fixed:
        r = fixed[1_000_000]["ns"] / fixed[10_000]["ns"]
        print()
        print(f"per-step time N=1e6 / N=1e4: {fixed[1_000_000]['ns']:.1f} / {fixed[10_000]['ns']:.1f} ns = {r:.3f}")

    # per state cost on a 3-state plant (Chua-Hartley, alpha = 0.98)
    sc = design_scheme(0.98, H, max(Ns) * H, args.tol)
    c3 = CIntegrator(sc, 3)
    T = min(max(Ns), 1_000_000) * H
    dt3 = best_time(lambda: c3.run(1, [0.0], [0.8, -2.0, 1.0], T, graded=False, store=False), 3)
    n3 = int(round(T / H))
    print(f"3-state Chua-Hartley (alpha 0.98, K = {sc.K}, M = {sc.M}, {sc.memory_per_state} doubles/state): "
          f"{dt3 / n3 * 1e9:.1f} ns/step = {dt3 / n3 / 3 * 1e9:.1f} ns/step/state (incl. the RHS)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

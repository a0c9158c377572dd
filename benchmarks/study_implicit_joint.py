"""The continuous-time closed loop (plant + controller as one system D^a X = F(t, X),
X = [x; estimates]) of the paper's design, integrated at step h by the implicit
product-trapezoidal corrector (fogen.fractional.implicit, Newton with the sympy
Jacobian) and, for comparison, by the explicit PECE (the fixed-memory twin, what
`fogen simulate` runs in C).  docs/sampled_design.md, section "continuous time".

    python benchmarks/study_implicit_joint.py [--spec examples/paper_second_order_tracking.yaml]
                                              [--h 0.01] [--t-end 40] [--smoke]

--smoke: 0.5 s (the tests run it).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fogen.codegen.pipeline import Build  # noqa: E402
from fogen.design.vocabulary import SmoothSign  # noqa: E402
from fogen.fractional.caputo import reference_signal, signal_function  # noqa: E402
from fogen.fractional.fixed_memory import FixedMemoryIntegrator, design_scheme  # noqa: E402
from fogen.fractional.implicit import ImplicitFixedMemoryIntegrator, NewtonStall  # noqa: E402
from fogen.frontend.spec import load_spec  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def closed_loop(spec_path: Path, eps_min: float = 0.0):
    """F(t, X, r, dr, d), J = dF/dX and u(t, X, r, dr) as numpy functions
    (eps(t) = max(e^{-a t}, eps_min))."""
    spec = load_spec(str(spec_path))
    if eps_min > 0.0:
        spec = dataclasses.replace(spec, design=dataclasses.replace(spec.design, eps_min=sp.Rational(str(eps_min))))
    ctrl = Build(spec).derivation
    m = ctrl.model
    sim = spec.simulation
    theta = {s.symbol: float(v) for s, v in zip(m.theta_slots, [v for vec in sim.theta for v in vec])}
    est = [s.symbol for s in m.estimates]
    X = [*m.x, *est]

    def explicit(e):
        return ctrl.dag.expand(e).replace(SmoothSign, lambda z, eps: z / sp.sqrt(z ** 2 + eps ** 2))

    u = explicit(ctrl.u)
    rhs = [explicit(f).xreplace({m.u: u}).xreplace(theta) for f in ctrl.plant_rhs]
    laws = [explicit(f) for f in ctrl.adaptive_law]
    F = sp.Matrix(rhs + laws)
    J = F.jacobian(X)
    args = [m.t, *X, m.r, m.dr, m.d]
    fF = sp.lambdify(args, list(F), "numpy")
    fJ = sp.lambdify(args, J.tolist(), "numpy")
    fu = sp.lambdify(args, u, "numpy")
    x0 = [float(v) for v in sim.x0]
    init = sim.initial_estimates
    e0 = [float(v) for vec in init.theta_v for v in vec] + [float(v) for v in init.rho] + [float(init.D)]
    return spec, m, fF, fJ, fu, np.array(x0 + e0)


def run(spec_path: Path, h: float, t_end: float, implicit: bool, eps_min: float = 0.0):
    spec, m, fF, fJ, fu, X0 = closed_loop(spec_path, eps_min)
    alpha = float(m.alpha)
    ref = reference_signal(spec.simulation.r, m.alpha)
    dist = signal_function(spec.simulation.d)
    scheme = design_scheme(alpha, h, max(t_end, 1e4 * h), 1e-9, graded_startup=True)

    def inputs(t):
        tt = np.array([t])
        return float(ref.value(tt)[0]), float(ref.caputo(tt)[0]), float(dist(tt)[0])

    def F(t, X, rrd):
        return np.array(fF(t, *X, *rrd), dtype=float)

    def Jm(t, X, rrd):
        return np.array(fJ(t, *X, *rrd), dtype=float)

    rrd0 = inputs(0.0)
    cls = ImplicitFixedMemoryIntegrator if implicit else FixedMemoryIntegrator
    it = cls(scheme, X0, F(0.0, X0, rrd0), graded_startup=True)
    ts, us, Xs = [0.0], [float(fu(0.0, *X0, *rrd0))], [X0]
    newton = 0
    failed = None
    while it.next_time() <= t_end * (1 + 1e-12):
        t = it.next_time()
        rrd = inputs(t)
        if implicit:
            try:
                X, k = it.solve_corrector(t, lambda tt, Y: F(tt, Y, rrd), lambda tt, Y: Jm(tt, Y, rrd), 1e-11, 200)
            except NewtonStall:
                failed = t
                break
            newton = max(newton, k)
        else:
            X = it.correct(F(t, it.predict(), rrd))
        it.commit(X, F(t, X, rrd))
        ts.append(t)
        us.append(float(fu(t, *X, *rrd)))
        Xs.append(X)
        if not np.all(np.isfinite(X)) or np.max(np.abs(X[:m.n])) > 1e6:
            break
    t, u, Xa = np.array(ts), np.array(us), np.array(Xs)
    lq = t >= 0.75 * t[-1]
    r = ref.value(t)
    return {
        "t_last": float(t[-1]), "tv_per_s": float(np.sum(np.abs(np.diff(u[lq]))) / (t[lq][-1] - t[lq][0])),
        "z1_max_lq": float(np.max(np.abs(Xa[lq, 0] - r[lq]))), "u_sup": float(np.max(np.abs(u))),
        "D_final": float(Xa[-1, -1]), "D_sup": float(np.max(Xa[:, -1])), "newton_max": newton,
        "newton_failed_at": failed,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples" / "paper_second_order_tracking.yaml"))
    ap.add_argument("--h", type=float, default=0.01)
    ap.add_argument("--t-end", type=float, default=40.0)
    ap.add_argument("--eps-min", type=float, action="append",
                    help="floor of eps(t) (repeatable; default: 0 = the paper's eps = e^{-a t})")
    ap.add_argument("--smoke", action="store_true", help="0.5 s (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.t_end = 0.5
    print("| solver | eps_min | h | t reached | TV(u)/s LQ | max z1 LQ | sup u | D_hat final | D_hat sup "
          "| max Newton steps | Newton stalled at | wall [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for eps_min in args.eps_min or [0.0]:
        for implicit in (False, True):
            t0 = time.perf_counter()
            r = run(Path(args.spec), args.h, args.t_end, implicit, eps_min)
            stalled = r["newton_failed_at"]
            print(f"| {'implicit (Newton)' if implicit else 'explicit PECE'} | {eps_min:g} | {args.h} | "
                  f"{r['t_last']:.6g} | {r['tv_per_s']:.4g} | {r['z1_max_lq']:.3g} | {r['u_sup']:.4g} | "
                  f"{r['D_final']:.4g} | {r['D_sup']:.4g} | {r['newton_max'] if implicit else '-'} | "
                  f"{'-' if stalled is None else f'{stalled:.4g}'} | {time.perf_counter() - t0:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

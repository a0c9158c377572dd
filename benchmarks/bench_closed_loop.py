"""Closed loop of the paper's Chua-Hartley example (3 plant states + 9
estimates = 12 fractional states): wall time of `fogen.simulation.simulate` (emitted C,
fixed-memory integrator) against the same loop driven from Python (sympy
lambdify of the derived expressions + the Python full-memory ABM of
fogen.fractional.abm), measured in the same run.

Run: python benchmarks/bench_closed_loop.py [--steps 100000] [--smoke]

--smoke: 100 steps (the tests run it).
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
from fogen.fractional.abm import AdamsBashforthMoulton  # noqa: E402
from fogen.fractional.caputo import reference_signal, signal_function  # noqa: E402
from fogen.simulation.simulate import simulate  # noqa: E402
from fogen.frontend.spec import load_spec  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def python_rhs(ctrl, sim):
    """F(t, X) from sympy.lambdify of the expanded closed-loop expressions."""
    m = ctrl.model
    est = [s.symbol for s in m.estimates]
    theta = {s.symbol: float(v) for s, v in zip(m.theta_slots, [v for vec in sim.theta for v in vec])}
    u = ctrl.dag.expand(ctrl.u)
    rhs = [ctrl.dag.expand(e).xreplace({m.u: u}).xreplace(theta) for e in ctrl.plant_rhs]
    laws = [ctrl.dag.expand(e) for e in ctrl.adaptive_law]
    args = [m.t, *m.x, m.r, m.dr, m.d, *est]
    f = sp.lambdify(args, rhs + laws + [u], modules=[{"SmoothSign": lambda z, e: z / np.hypot(z, e)}, "math"])
    ref, dist = reference_signal(sim.r, m.alpha), signal_function(sim.d)

    def F(t, X):
        ta = np.array([t])
        out = f(t, *X[:m.n], ref.value(ta)[0], ref.caputo(ta)[0], dist(ta)[0], *X[m.n:])
        return np.array(out[:-1])

    return F


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--smoke", action="store_true", help="100 steps (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.steps = 100
    spec = load_spec(str(ROOT / "examples" / "chua_hartley.yaml"))
    h = float(spec.simulation.h)
    t_end = args.steps * h
    spec = dataclasses.replace(spec, integrator=dataclasses.replace(spec.integrator,
                                                                   horizon=max(spec.integrator.horizon, t_end)))
    b = Build(spec)
    ctrl, code = b.derivation, b.code
    simulate(ctrl, code, t_end=10 * h, progress=False)   # compile outside the timing
    t0 = time.perf_counter()
    res = simulate(ctrl, code, t_end=t_end, progress=False)
    t_c = time.perf_counter() - t0
    m = ctrl.model
    F = python_rhs(ctrl, spec.simulation)
    X0 = np.concatenate([res.data[0, 1:1 + m.n], res.data[0, -m.n_est:]])
    t0 = time.perf_counter()
    Y = AdamsBashforthMoulton(float(m.alpha), h).solve(F, X0, args.steps).y
    t_py = time.perf_counter() - t0
    print(f"Chua-Hartley closed loop, {m.n + m.n_est} fractional states, {args.steps} steps of h = {h}")
    print(f"{'driver':<44} {'wall s':>8} {'us/step':>9} {'ratio':>7}")
    print(f"{'Python: sympy lambdify + full-memory ABM':<44} {t_py:8.2f} {1e6 * t_py / args.steps:9.1f} {1.0:7.1f}")
    print(f"{'fogen simulate (emitted C, fixed memory)':<44} {t_c:8.2f} {1e6 * t_c / args.steps:9.1f} "
          f"{t_py / t_c:7.1f}")
    print("(fogen simulate includes evaluating r, D^a r, d at every node and reading the state back)")
    print(f"final |x| fogen {np.linalg.norm(res.data[-1, 1:1 + m.n]):.3e}, Python ABM {np.linalg.norm(Y[-1, :m.n]):.3e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

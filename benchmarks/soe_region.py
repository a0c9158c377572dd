"""The measurement behind the integrator's feasible region (fogen.frontend.spec:
TOL_MIN, MAX_HORIZON_STEPS, SOE_MODE_ESTIMATE_MAX).

For corners of the accepted region (and a few points outside it) the kernel fit
of fogen.fractional.kernel.design_soe is run as design_scheme runs it (fit on
[K h, margin x horizon], at least 16 modes) and the modes it needs are printed
next to the Braess-Hackbusch estimate the spec checks. Inside the region the fit
must succeed with at most 80 modes.

    python benchmarks/soe_region.py            # about 5 minutes on one core
    python benchmarks/soe_region.py --smoke    # tol 1e-3, alpha 0.5 only (the tests run it)
"""

from __future__ import annotations

import argparse
import sys
import time

from fogen.fractional.fixed_memory import DEFAULT_MARGIN, DEFAULT_WINDOW, GRADED_M
from fogen.fractional.kernel import braess_estimate, design_soe
from fogen.frontend.spec import MAX_HORIZON_STEPS, TOL_MIN, integrator_design_problem, max_horizon_steps

ALPHAS = (0.001, 0.01, 0.5, 0.95)
TOLS = (1e-3, 1e-6, 1e-9, 1e-11, TOL_MIN)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="tol 1e-3, alpha 0.5 only (the tests run this)")
    args = ap.parse_args(argv)
    tols, alphas = ((TOLS[0],), (0.5,)) if args.smoke else (TOLS, ALPHAS)
    print(f"{'tol':>8} {'steps':>9} {'alpha':>6} {'estimate':>8} {'modes':>6} {'accepted':>8} {'s':>6}")
    for tol in tols:
        steps = min(max_horizon_steps(tol), MAX_HORIZON_STEPS)
        for alpha in alphas:
            ratio = max(DEFAULT_MARGIN * steps / DEFAULT_WINDOW, 2.0)
            t0 = time.perf_counter()
            try:
                modes = design_soe(alpha, float(DEFAULT_WINDOW), DEFAULT_MARGIN * steps, tol,
                                   min_modes=GRADED_M).modes
            except ValueError:
                modes = "FAIL"
            accepted = integrator_design_problem(alpha, 1, int(steps), tol) is None
            print(f"{tol:8.0e} {steps:9.3g} {alpha:6g} {braess_estimate(ratio, tol):8d} {modes!s:>6} "
                  f"{accepted!s:>8} {time.perf_counter() - t0:6.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Long run of the fixed-memory Caputo differentiator: 1.2e6 samples (t = 12,000 s, h = 0.01)
of sin(t/2), alpha 0.5 and 0.98, the scheme designed for that horizon (the C of
templates/ref.c.j2, what firmware builds ship, through tests/support/c_differentiator.py).

Verdict (exit 0 PASS, 1 FAIL; a check, not a timing: `make soak` runs it after `make test`):
every sample is taken and none is flagged beyond the horizon; the deviation from full-memory
L1 (FFT convolution) stays within the kernel-fit bound to the end; the error against the exact
Caputo derivative stays within the L1 + kernel-fit bound (every 997th sample and the last 5000).
The bounds are those of tests/test_fractional_differentiator.py (tests/support/differentiator_bounds.py).

    python benchmarks/differentiator_long_run.py [--samples 1200000] [--smoke]

--smoke: 10^4 samples, alpha 0.5 (the tests run it).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import scipy.signal
import sympy as sp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from fogen.core.symbols import TIME  # noqa: E402
from fogen.fractional.differentiator import design_differentiator, l1_weights  # noqa: E402
from support.c_differentiator import CDifferentiator  # noqa: E402
from support.differentiator_bounds import exact, l1_bound, soe_bound  # noqa: E402

H = 0.01
ALPHAS = (0.5, 0.98)
R1_MAX, R2_MAX = 0.5, 0.25          # max |r'|, max |r''| of sin(t/2)


def failures(alpha: float, n: int) -> list[str]:
    """The conditions of the verdict that one run of n samples breaks."""
    s = design_differentiator(alpha, H, n * H)
    tt = np.arange(n + 1) * H
    r = np.sin(0.5 * tt)
    out, flags, k = CDifferentiator(s).run(r)
    found = []
    if not (k == n and not flags.any() and n <= s.horizon_steps):
        found.append(f"{k} of {n} samples taken, {int(flags.sum())} flagged beyond the horizon "
                     f"({s.horizon_steps} steps)")
    full = scipy.signal.fftconvolve(l1_weights(alpha, H, n), np.diff(r))[:n]
    fft_round = 1e-13 * np.abs(full).max() * math.log2(n)
    excess = np.abs(out - full) - (soe_bound(s, R1_MAX, tt[1:]) + fft_round)
    if not np.all(excess <= 0):
        found.append(f"|fixed - full L1| beyond the kernel-fit bound at {int(np.sum(excess > 0))} samples, "
                     f"first t = {tt[1:][np.argmax(excess > 0)]:.6g}")
    idx = np.unique(np.concatenate([np.arange(0, n, 997), np.arange(max(n - 5000, 0), n)]))
    err = np.abs(out[idx] - exact(sp.sin(TIME / 2), alpha, tt[1:][idx]))
    bound = l1_bound(alpha, R2_MAX, H) + soe_bound(s, R1_MAX, tt[1:][idx]) + 1e-12
    if not np.all(err <= bound):
        found.append(f"error against the exact derivative beyond the L1 + kernel-fit bound at "
                     f"{int(np.sum(err > bound))} of {idx.size} checked samples (max ratio {np.max(err / bound):.3g})")
    return found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_200_000)
    ap.add_argument("--smoke", action="store_true", help="10^4 samples, alpha 0.5 (the tests run this)")
    args = ap.parse_args(argv)
    n = 10_000 if args.smoke else args.samples
    if n < 2:
        ap.error("--samples must be at least 2")
    failed = []
    for alpha in ALPHAS[:1] if args.smoke else ALPHAS:
        t0 = time.perf_counter()
        problems = failures(alpha, n)
        print(f"alpha {alpha}: {n} samples of sin(t/2), h = {H}, in {time.perf_counter() - t0:.1f} s: "
              + ("ok" if not problems else "; ".join(problems)), flush=True)
        failed += problems
    print("FAIL" if failed else "PASS")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

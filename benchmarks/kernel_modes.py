"""How many exponential modes the kernel needs (issue 21, item 1): fogen's deterministic fit
against the Braess-Hackbusch estimate the reader uses, the issue's estimate
ln(1/tol) ln(T/(K h))/pi^2, and a free-node minimax refinement of the same fit.

fogen's fit (fogen/fractional/kernel.py): nodes on a geometric grid with tuned ends, weights
by least squares, the smallest M whose measured relative error on [K h, margin T] is <= tol.
The refinement here is a lower-bound probe, not a product path: starting from fogen's nodes
and weights at M modes, it minimises the L_p norm of the relative error (p = 4 ... 128,
continuation) over all 2M parameters (L-BFGS, float64), which approaches the minimax error of
M exponentials; where the refined error at M - k modes is still above tol, fogen's M is within
k modes of the best M exponentials can do. The table also gives the error-vs-modes curve
(fogen's fit and the refined one) for one case, written to docs/figures/kernel_modes.png.

    python benchmarks/kernel_modes.py [--smoke] [--figure PATH]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def issue_estimate(X: float, tol: float) -> float:
    return math.log(1.0 / tol) * math.log(X) / math.pi ** 2


def refined_error(alpha: float, X: float, M: int, points: int = 3000) -> float:
    """Minimax probe: L_p continuation over nodes and weights from fogen's fit at M modes."""
    from scipy.optimize import minimize

    from fogen.fractional.kernel import fit_unit

    mu0, w0, _ = fit_unit(alpha, X, M)
    x = np.geomspace(1.0, X, points)
    g = x ** (alpha - 1.0)
    params = np.concatenate([w0, np.log(mu0)])

    def rel(q):
        w, mu = q[:M], np.exp(q[M:])
        E = np.exp(-np.outer(x, mu))
        return (E @ w) / g - 1.0, E

    best = float(np.abs(rel(params)[0]).max())
    for p in (4, 16, 64, 128):
        def f(q):
            r, E = rel(q)
            m = np.abs(r).max()
            s = (np.abs(r) / m) ** p
            S = s.sum()
            dr = S ** (1.0 / p - 1.0) * (np.abs(r) / m) ** (p - 1) * np.sign(r)
            w, mu = q[:M], np.exp(q[M:])
            gw = (E / g[:, None]).T @ dr
            gu = -(w * mu) * ((E * x[:, None] / g[:, None]).T @ dr)
            return m * S ** (1.0 / p), np.concatenate([gw, gu])

        with np.errstate(over="ignore", invalid="ignore"):
            res = minimize(f, params, jac=True, method="L-BFGS-B", options=dict(maxiter=1500))
        if np.all(np.isfinite(res.x)):
            params = res.x
            best = min(best, float(np.abs(rel(params)[0]).max()))
    return best


def run(cases, probe: int) -> list[str]:
    from fogen.fractional.fixed_memory import DEFAULT_MARGIN, DEFAULT_WINDOW
    from fogen.fractional.kernel import braess_estimate, design_soe, fit_unit

    lines = ["| alpha | h | horizon | X = margin T/(K h) | tol | fogen M | B-H estimate | issue estimate "
             "| refined error at M-1 | at M-2 | design s |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for alpha, h, T, tol in cases:
        K = DEFAULT_WINDOW
        X = DEFAULT_MARGIN * T / (K * h)
        start = time.perf_counter()
        soe = design_soe(alpha, K * h, DEFAULT_MARGIN * T, tol, min_modes=16)
        took = time.perf_counter() - start
        M = soe.modes
        probes = [refined_error(alpha, X, M - k) if probe else math.nan for k in (1, 2)]
        lines.append(f"| {alpha:g} | {h:g} | {T:g} | {X:.3g} | {tol:g} | {M} | {braess_estimate(X, tol)} "
                     f"| {issue_estimate(X, tol):.1f} | {probes[0]:.3g} | {probes[1]:.3g} | {took:.2f} |")
    lines += ["", "A refined error above tol at M-1 means no set of M-1 exponentials found by the probe meets "
              "tol: fogen's count is then the probe's best too.", ""]
    return lines


def curve(alpha: float, X: float, Ms, figure: Path | None, probe: bool) -> list[str]:
    from fogen.fractional.kernel import fit_unit

    rows = ["| M | fogen's fit: max rel. error | refined (probe) |", "| --- | --- | --- |"]
    fit, ref = [], []
    for M in Ms:
        fit.append(fit_unit(alpha, X, M)[2])
        ref.append(refined_error(alpha, X, M) if probe else math.nan)
        rows.append(f"| {M} | {fit[-1]:.3g} | {ref[-1]:.3g} |")
    if figure is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        ax.semilogy(Ms, fit, "o-", label="fogen's fit (geometric nodes, least squares)")
        if probe:
            ax.semilogy(Ms, ref, "s--", label="free-node L_p refinement (minimax probe)")
        est = [16 * math.exp(-math.pi ** 2 * M / math.log(8 * X)) for M in Ms]
        ax.semilogy(Ms, est, ":", label="Braess-Hackbusch 16 exp(-pi^2 M / ln 8X)")
        ax.set_xlabel("modes M")
        ax.set_ylabel("max relative kernel error")
        ax.set_title(f"alpha = {alpha:g}, X = {X:.3g}")
        ax.legend(fontsize=7)
        figure.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(figure, dpi=110, bbox_inches="tight")
        rows.append(f"\n(figure: {figure.relative_to(ROOT) if figure.is_relative_to(ROOT) else figure})")
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="one small case, no probe (the tests run this)")
    parser.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "kernel_modes.png")
    args = parser.parse_args(argv)
    if args.smoke:
        print("\n".join(run([(0.95, 0.01, 10.0, 1e-6)], probe=0)))
        return 0
    cases = [(0.95, 0.01, 1e4, 1e-9), (0.95, 0.001, 1e4, 1e-9), (0.5, 0.01, 1e4, 1e-9), (0.95, 0.01, 1e3, 1e-9)]
    print("\n".join(run(cases, probe=1)))
    print("\n".join(curve(0.95, 10 * 1e4 / (4 * 0.01), list(range(24, 40, 3)), args.figure, probe=True)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

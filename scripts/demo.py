"""`make demo`: the paper's Example 1 (tracking) against its deployable `sampled` variant.

Builds (the C into <output>/<name>/) and verifies examples/paper_second_order_tracking.yaml
(the paper's design) and examples/paper_second_order_sampled.yaml (preset: sampled), simulates both in sampled
mode (the firmware's step every h, u held; the CLI's default), prints one comparison
line each and draws one overlay figure (<output>/demo_overlay.png): u, x1 against r, and
abs z1 (log scale) of both runs.

    python scripts/demo.py [-o out/demo] [--t-end T]     (default 120 s)
    python scripts/demo.py --smoke [-o DIR]             (3 s; into a temporary folder unless -o)

Exit status: 0 when both specs built, verified and ran (the paper's design chattering or
diverging in the sampled loop is the point of the comparison, not a failure); 1 when a
verification failed; 2 on bad options.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEMO_T_END = 120.0
SMOKE_T_END = 3.0
SPECS = (("paper's design", ROOT / "examples" / "paper_second_order_tracking.yaml"),
         ("sampled preset", ROOT / "examples" / "paper_second_order_sampled.yaml"))


def comparison_line(label: str, res) -> str:
    """TV(u)/s and max |z1| over the last quarter, sup |u|, final D_hat, diverged-at."""
    from fogen.simulation.metrics import last_quarter, max_abs, total_variation_rate

    t, u = res.t, res.column("u")
    lq = last_quarter(t)
    diverged = f"DIVERGED at t = {t[-1]:.4g} s" if res.stopped else f"no divergence in {t[-1]:g} s"
    return (f"{label:>15}: TV(u)/s (last quarter) {total_variation_rate(t[lq], u[lq]):9.4g}, "
            f"max|z1| (last quarter) {max_abs(res.column('z1'), lq):9.3g}, sup|u| {max_abs(u):9.4g}, "
            f"final D_hat {res.column('D')[-1]:7.4g}, {diverged}")


OVERLAY = "demo_overlay.png"
PANELS = ("u", "x1", "z1")          # the rows of the overlay, top to bottom


def overlay(results, path: Path) -> Path:
    """One PNG, three panels over t: u of both runs; x1 of both runs against r; abs z1 of
    both runs (log scale: the preset's residual and the paper's design's growth on one axis)."""
    import numpy as np
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 8.4), layout="constrained")
    axes = fig.subplots(len(PANELS), 1, sharex=True)
    styles = ({"lw": 0.4, "color": "tab:red"}, {"lw": 1.4, "color": "tab:blue"})
    for (label, _), res, style in zip(SPECS, results, styles):
        name = f"{label}{' (diverged)' if res.stopped else ''}"
        axes[0].plot(res.t, res.column("u"), label=name, **style)
        axes[1].plot(res.t, res.column("x1"), label=f"x1, {name}", **style)
        z1 = np.abs(res.column("z1"))
        axes[2].plot(res.t, np.where(z1 > 0, z1, np.nan), label=name, **style)
    ref = results[-1]
    axes[1].plot(ref.t, ref.column("r"), color="black", lw=0.9, ls="--", label="r")
    axes[0].set_ylabel("u")
    axes[0].set_ylim(-30, 30)
    axes[1].set_ylabel("x1, r")
    axes[1].set_ylim(-2, 2)
    axes[2].set_ylabel("abs z1 = abs(x1 - r)")
    axes[2].set_yscale("log")
    axes[2].set_ylim(1e-5, 10)            # the preset's residual; a diverging run leaves through the top
    axes[2].set_xlabel("t [s]")
    axes[0].set_title("Example 1 tracking, sampled at h = 0.01 with u held: the paper's design vs preset sampled")
    for ax in axes:
        ax.legend(loc="upper right", fontsize="small")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="scripts/demo.py", description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", help="output folder (default out/demo)")
    p.add_argument("--t-end", type=float, default=DEMO_T_END,
                   help=f"horizon [s] (default {DEMO_T_END:g}: the paper's design diverges before it)")
    p.add_argument("--smoke", action="store_true",
                   help=f"--t-end {SMOKE_T_END:g}, into a temporary folder unless -o (the tests run this)")
    args = p.parse_args(argv)
    if not args.t_end > 0:
        p.error("--t-end must be > 0")
    if args.smoke:
        args.t_end = SMOKE_T_END
        if args.output is None:
            with tempfile.TemporaryDirectory(prefix="fogen-demo-") as tmp:
                return run(Path(tmp), args.t_end)
    return run(Path(args.output or "out/demo"), args.t_end)


def run(out: Path, t_end: float) -> int:
    """Build, verify and simulate both specs into `out`; the comparison lines and the overlay."""
    import sympy as sp

    import fogen
    from fogen.checks.verify import verify
    from fogen.frontend.spec import load_spec, simulation_overrides
    from fogen.simulation.simulate import simulate, write_csv

    results, failed = [], False
    for label, path in SPECS:
        spec = load_spec(path)
        spec = simulation_overrides(spec, t_end=sp.Rational(repr(t_end)))
        b = fogen.build(spec, out=out / spec.name)
        report = verify(b.derivation, b.code, build=b)      # with the closed-loop runs (its WARN passes)
        print(f"demo: {path.name}: C in {out / spec.name}, verify {'passed' if report.passed else 'FAILED'}",
              flush=True)
        for check in report.checks:
            print(f"demo:     {check.line()}")
        failed |= not report.passed
        res = simulate(b.derivation, b.code, mode="sampled", progress=False, samples_only=True)
        write_csv(res, out / f"{spec.name}.csv")
        results.append(res)
    print()
    for (label, _), res in zip(SPECS, results):
        print(comparison_line(label, res))
    print(f"\ndemo: wrote {overlay(results, out / OVERLAY)} and the CSV files in {out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

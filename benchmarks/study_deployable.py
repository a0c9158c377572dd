"""The measurements of docs/method.md#deployable-modifications: Example 1 tracking with the
deployable modifications, run as it ships, one markdown row per variant on stdout.

    python benchmarks/study_deployable.py [T] [--variant NAME ...] [--smoke]

T: the horizon in s (default 40). Every variant is examples/paper_second_order_tracking.yaml
with spec keys added (the modifications are in the emitted C), run by the product's sampled
driver: fogen.simulate(mode="sampled"), `<name>_step` every h = 0.01 with u held and the plant on
h/10 (`<name>_smp_*`), the rows logged at t = k h. "LQ": the last quarter of the run.
--smoke: two variants for 1 s (the tests run it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import fogen  # noqa: E402
from fogen.frontend.spec import with_overrides  # noqa: E402
from fogen.simulation.metrics import last_quarter, max_abs, total_variation_rate  # noqa: E402

TRACKING = ROOT / "examples" / "paper_second_order_tracking.yaml"
H = 0.01
SAMPLED = {"design.preset": "sampled"}
VARIANTS = {   # spec keys added to the tracking example
    "paper": {},
    "layer 0.117, no D_max": {"design.boundary_layer": 0.117},
    "sampled D_max 5": {**SAMPLED, "design.D_max": 5},
    "sampled D_max 10": {**SAMPLED, "design.D_max": 10},
    "sampled D_max 20": {**SAMPLED, "design.D_max": 20},
    "sampled D_max 20, fixed layer": {**SAMPLED, "design.D_max": 20, "design.boundary_layer": "auto"},
    "sampled D_max 20 + sigma_D 1e-3": {**SAMPLED, "design.D_max": 20, "design.leakage": {"sigma_D": 0.001}},
    "sampled D_max 20 + dead zone": {**SAMPLED, "design.D_max": 20, "design.dead_zone": True},
    "sampled D_max 20 + sigma_theta = sigma_rho = 1e-3":
        {**SAMPLED, "design.D_max": 20, "design.leakage": {"sigma_theta": 0.001, "sigma_rho": 0.001}},
    "sampled D_max 20 + sigma_theta = sigma_rho = 1e-4":
        {**SAMPLED, "design.D_max": 20, "design.leakage": {"sigma_theta": 0.0001, "sigma_rho": 0.0001}},
}
SMOKE = ("paper", "sampled D_max 20")
HEAD = ["variant", "T [s]", "TV(u)/s LQ", "max abs z1 LQ", "sup abs u", "sup D_hat", "D_hat(T)", "sup abs theta_hat",
        "sup abs rho_hat", "outcome"]


def run(variant: str, t_end: float) -> dict:
    """One variant for t_end seconds in the sampled loop: the row's figures."""
    spec = with_overrides(fogen.load_spec(TRACKING), VARIANTS[variant], origin=f"variant {variant!r}")
    res = fogen.simulate(spec, t_end, h=H, mode="sampled")
    t, u, lq = res.t, res.u, last_quarter(res.t)
    est = res.estimates
    theta = np.hstack([v for k, v in est.items() if k.startswith("theta")])
    outcome = {"ok": "ok", "diverged": f"diverged at {t[-1]:.4g} s"}.get(res.status, res.status)
    if res.step_errors:
        outcome += "; " + ", ".join(f"{name} at {count} samples" for name, (count, _) in res.step_errors.items())
    return {"tv": total_variation_rate(t[lq], u[lq]), "z1": max_abs(res.z[:, 0], lq), "u": max_abs(u),
            "D_sup": float(np.max(est["D"])), "D_end": float(est["D"][-1, 0]), "theta": max_abs(theta),
            "rho": max_abs(est["rho"]) if est["rho"].size else float("nan"), "outcome": outcome}


def row(variant: str, t_end: float, r: dict, seconds: float) -> str:
    cells = [variant, f"{t_end:g}", f"{r['tv']:.3g}", f"{r['z1']:.3g}", f"{r['u']:.3g}", f"{r['D_sup']:.4g}",
             f"{r['D_end']:.4g}", f"{r['theta']:.3g}", f"{r['rho']:.3g}", r["outcome"]]
    return "| " + " | ".join(cells) + f" |  <!-- {seconds:.0f} s -->"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("t_end", nargs="?", type=float, default=40.0, metavar="T", help="horizon in s (default 40)")
    ap.add_argument("--variant", action="append", choices=list(VARIANTS), help="only these (default: all)")
    ap.add_argument("--smoke", action="store_true", help=f"{', '.join(SMOKE)} for 1 s (the tests run this)")
    args = ap.parse_args(argv)
    if not args.t_end > 0:
        ap.error("T must be > 0")
    t_end, names = (1.0, list(SMOKE)) if args.smoke else (args.t_end, args.variant or list(VARIANTS))
    print("| " + " | ".join(HEAD) + " |\n|" + "---|" * len(HEAD))
    for name in names:
        t0 = time.perf_counter()
        print(row(name, t_end, run(name, t_end), time.perf_counter() - t0), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

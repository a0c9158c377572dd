"""The measurements of docs/method.md#deployable-modifications: Example 1 tracking with the
deployable modifications, in the sampled (ZOH) loop, markdown rows on stdout.

    python benchmarks/study_deployable.py T [VARIANT ...]      (T: horizon in s; default: all variants)

The loop is benchmarks/sampled_loop.py (plant on h/10 with u held, the controller's emitted C
at t = kh in the firmware's step order), here with no run-time modification: the
modifications are in the emitted C, from the spec keys of each variant. "LQ": the last
quarter of the run.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from sampled_loop import Modification, SampledLoop  # noqa: E402  (benchmarks/sampled_loop.py)

TRACKING = HERE.parent / "examples" / "paper_second_order_tracking.yaml"
VARIANTS = {   # design keys added to the tracking example
    "paper": "",
    "layer 0.117, no D_max": "  boundary_layer: 0.117",
    "sampled D_max 5": "  preset: sampled\n  D_max: 5",
    "sampled D_max 10": "  preset: sampled\n  D_max: 10",
    "sampled D_max 20": "  preset: sampled\n  D_max: 20",
    "sampled D_max 20, adaptive layer": "  preset: sampled\n  D_max: 20\n  boundary_layer: adaptive",
    "sampled D_max 20 + sigma_D 1e-3": "  preset: sampled\n  D_max: 20\n  leakage: {sigma_D: 0.001}",
    "sampled D_max 20 + dead zone": "  preset: sampled\n  D_max: 20\n  dead_zone: true",
    "sampled D_max 20 + sigma_theta = sigma_rho = 1e-3":
        "  preset: sampled\n  D_max: 20\n  leakage: {sigma_theta: 0.001, sigma_rho: 0.001}",
    "sampled D_max 20 + sigma_theta = sigma_rho = 1e-4":
        "  preset: sampled\n  D_max: 20\n  leakage: {sigma_theta: 0.0001, sigma_rho: 0.0001}",
}
HEAD = ("| variant | T [s] | TV(u)/s LQ | max abs z1 LQ | sup abs u | sup D_hat | D_hat(T) | sup abs theta_hat "
        "| sup abs rho_hat | diverged at |\n|---|---|---|---|---|---|---|---|---|---|")


def spec_file(variant: str, folder: Path) -> Path:
    text = TRACKING.read_text().replace("  a: 1 ", "  a: 1\n" + VARIANTS[variant] + "\n  #", 1)
    name = f"variant{list(VARIANTS).index(variant)}"
    path = folder / f"{name}.yaml"
    path.write_text(text.replace("name: paper_second_order_tracking", f"name: {name}"))
    return path


def main(argv: list[str]) -> int:
    T = float(argv[0]) if argv else 40.0
    names = argv[1:] or list(VARIANTS)
    print(HEAD)
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            t0 = time.perf_counter()
            loop = SampledLoop(spec_file(name, Path(tmp)), h=0.01, M=10, horizon=max(T, 1e4))
            r = loop.run(Modification(), T)
            print(f"| {name} | {T:g} | {r['tv_per_s']:.3g} | {r['z1_max_lq']:.3g} | {r['u_sup']:.3g} | "
                  f"{r['D_stored_sup']:.4g} | {r['D_stored_final']:.4g} | {r['theta_sup']:.3g} | {r['rho_sup']:.3g} | "
                  f"{r['diverged_at']} |  <!-- {time.perf_counter() - t0:.0f} s -->", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

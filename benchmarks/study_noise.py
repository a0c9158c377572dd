"""Measurement noise and run warnings: the numbers behind docs/method.md#measurement-noise,
#noise-aware-boundary-layer, #dead-zone and #run-warnings (generated, never typed).

    python benchmarks/study_noise.py [-o docs/noise.md] [--t-end 200] [--quick] [--smoke]

--smoke: section 2 only, 2 s, no layer scan, on stdout (the tests run it).

1. The chattering threshold of `fogen simulate`'s warnings against every bundled example as it
   ships (sampled mode): TV(u)/s over the last quarter, the range of u there, their ratio per
   sample (TV(u) h / range), and the verdict.
2. Example 1 with the `sampled` preset (examples/paper_second_order_sampled.yaml), h = 0.01,
   t_end = 200 s, measurement noise std in {0, 1e-3, 1e-2} on both states (seed 0): the layer of
   the noise-free rule, the noise-aware layer (boundary_layer: adaptive with simulation.noise),
   and that with dead_zone: auto; then the layer scanned at each std.
3. The issue's goals for the noisy runs, and the floor the nominal feedback alone puts on TV(u)/s.
Every run goes through the emitted C (fogen.simulation.simulate, sampled mode).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fogen.codegen.pipeline import Build  # noqa: E402
from fogen.design.model import build_model  # noqa: E402
from fogen.design.modifications.noise_rules import chain_rows, noise_on_zn, noise_slope  # noqa: E402
from fogen.frontend.spec import load_spec, simulation_overrides, with_overrides  # noqa: E402
from fogen.simulation import metrics as M  # noqa: E402
from fogen.simulation.diagnostics import CHATTER_FRACTION, chatter_threshold  # noqa: E402
from fogen.simulation.simulate import simulate  # noqa: E402

EXAMPLE = ROOT / "examples" / "paper_second_order_sampled.yaml"
STDS = (0.0, 1e-3, 1e-2)
SCAN = (0.467, 0.825, 1.0, 2.0, 4.0, 8.0)
GOALS = {1e-3: (5.0, 0.02), 1e-2: (25.0, None)}      # std -> (TV(u)/s at most, last-quarter max|z1| at most)


def fmt(v: float, digits: int = 4) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}g}"


def run(spec):
    build = Build(spec)
    res = simulate(build, mode="sampled", progress=False, samples_only=True)
    t, u = res.t, res.column("u")
    lq = M.last_quarter(t)
    D = res.column("D")
    d_max = float(spec.design.D_max)
    return dict(eps=float(build.model.eps_min), dz=build.model.dead_zone_width,
                tv=math.nan if res.stopped else M.total_variation_rate(t[lq], u[lq]),
                z1=math.nan if res.stopped else M.max_abs(res.column("z1"), lq), sup_u=M.max_abs(u),
                sup_D=M.max_abs(D), at_D_max=float(np.mean(D[:-1] >= d_max * (1 - 1e-9))),
                sup_est=max(M.max_abs(res.column(c)) for c in res.est_names),
                status=res.outcome, warnings=", ".join(w.kind for w in res.warnings) or "none")


def section_warnings(out: list[str]) -> None:
    out += ["## The chattering threshold", "",
            f"Every bundled example as it ships (`fogen simulate`, sampled mode). The warning fires when "
            f"TV(u)/s over the last quarter exceeds {CHATTER_FRACTION:g} × (range of u there) / h, i.e. when the "
            "ratio below exceeds it (a period-2 alternation over the whole range has ratio 1).", "",
            "| example | design | TV(u)/s (LQ) | range of u (LQ) | TV(u) h / range | warning |",
            "| --- | --- | --- | --- | --- | --- |"]
    for path in sorted((ROOT / "examples").glob("*.yaml")):
        if path.stem.endswith(("_sweep", "_space")):
            continue
        spec = load_spec(path)
        res = simulate(Build(spec), mode="sampled", progress=False, samples_only=True)
        tv, threshold, spread = chatter_threshold(res.t, res.column("u"), res.h)
        design = "preset sampled" if spec.design.preset == "sampled" else "the paper's"
        out.append(f"| `{path.name}` | {design} | {fmt(tv)} | {fmt(spread)} | {fmt(tv * res.h / spread, 3)} | "
                   f"{'chattering' if tv > threshold else 'none'} |")
    out.append("")


def noisy(spec0, std, t_end, *, aware: bool, dead_zone: bool = False, eps: float | None = None):
    """The example at this noise std; aware=False keeps the layer of the noise-free rule."""
    spec = simulation_overrides(spec0, t_end=t_end, noise=std if std > 0 else None)
    if dead_zone:
        spec = with_overrides(spec, {"design.dead_zone": "auto"})
    if not aware:
        free = simulation_overrides(spec0, t_end=t_end)
        spec = dataclasses.replace(spec, design=dataclasses.replace(spec.design, eps_min=build_model(free).eps_min))
    if eps is not None:
        spec = dataclasses.replace(spec, design=dataclasses.replace(spec.design, eps_min=eps))
    return spec


def section_noise(out: list[str], t_end: float, quick: bool) -> dict:
    spec0 = load_spec(EXAMPLE)
    c = [float(v) for v in spec0.design.c]
    D_max = float(spec0.design.D_max)
    h = float(spec0.simulation.h)
    t_n, a_n = chain_rows(c)
    out += ["## Noise on Example 1 with the `sampled` preset", "",
            f"`{EXAMPLE.relative_to(ROOT)}`, h = {h:g}, t_end = {t_end:g} s, white noise of the std below on both "
            "measured states (seed 0), sampled mode. The nominal chain at zero estimates "
            f"(`fogen.design.modifications.noise_rules.chain_rows`): z_n = {t_n} x, v without the robust term = {a_n} x.", "",
            "| std | layer | eps_inf | slope D_max/eps_inf | dead zone | TV(u)/s (LQ) | max abs z1 (LQ) | sup abs u "
            "| D_hat at D_max | sup abs est | status | warnings |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    results = {}
    for std in STDS:
        variants = [("noise-free rule", False, False)] if std == 0 else [
            ("noise-free rule", False, False), ("noise-aware", True, False), ("noise-aware + dead_zone: auto", True, True)]
        for label, aware, dz in variants:
            r = run(noisy(spec0, std, t_end, aware=aware, dead_zone=dz))
            results[(std, label)] = r
            out.append(f"| {std:g} | {label} | {fmt(r['eps'])} | {fmt(D_max / r['eps'])} | "
                       f"{fmt(float(r['dz'])) if r['dz'] is not None else 'off'} | {fmt(r['tv'])} | {fmt(r['z1'])} | "
                       f"{fmt(r['sup_u'])} | {100 * r['at_D_max']:.0f} % | {fmt(r['sup_est'])} | {r['status']} | "
                       f"{r['warnings']} |")
    out += ["", "The noise-aware slope minimises J(s) = (k0 D_max / (k0 + s))² + ‖(a_n − s t_n) ∘ std‖² "
            "(`fogen.design.modifications.noise_rules.noise_slope`), capped by the stability rule; the dead zone is "
            "3 std of the noise on z_n wide (`noise_on_zn`):", "",
            "| std | noise std on z_n | 3 std (dead zone) | slope minimising J | stability slope | "
            "predicted TV(u)/s of the nominal feedback alone |", "| --- | --- | --- | --- | --- | --- |"]
    stab = D_max / float(build_model(simulation_overrides(spec0, t_end=t_end)).eps_min)
    for std in STDS[1:]:
        sz = noise_on_zn(c, [std] * len(c))
        floor = 2 / math.sqrt(math.pi) * math.sqrt(sum((a * std) ** 2 for a in a_n)) / h
        out.append(f"| {std:g} | {fmt(sz)} | {fmt(3 * sz)} | {fmt(noise_slope(c, [std] * len(c), D_max))} | "
                   f"{fmt(stab)} | {fmt(floor)} |")
    out += ["", "The last column is E|Δv|/h for white noise through the nominal gain a_n alone "
            "((2/√π) ‖a_n ∘ std‖ / h): what TV(u)/s cannot go below with these gains c, whatever the layer.", ""]
    if not quick:
        out += ["### The layer scanned", "", "The same runs with eps_inf set directly (adaptive floor, no dead zone):",
                "", "| std | eps_inf | slope | TV(u)/s (LQ) | max abs z1 (LQ) | sup abs u |", "| --- | --- | --- | --- | --- | --- |"]
        for std in STDS:
            for eps in SCAN:
                r = run(noisy(spec0, std, t_end, aware=True, eps=eps))
                out.append(f"| {std:g} | {eps:g} | {fmt(D_max / eps)} | {fmt(r['tv'])} | {fmt(r['z1'])} | "
                           f"{fmt(r['sup_u'])} |")
        out.append("")
    return results


def section_goals(out: list[str], results: dict, t_end: float) -> None:
    out += ["## The goals", "", f"The issue's goals for Example 1, preset, h = 0.01, {t_end:g} s:", "",
            "| std | run | TV(u)/s (LQ) | goal | max abs z1 (LQ) | goal | bounded | met |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for std, (tv_goal, z1_goal) in GOALS.items():
        for label in ("noise-free rule", "noise-aware", "noise-aware + dead_zone: auto"):
            r = results[(std, label)]
            bounded = r["status"] == "ok"
            met = bounded and r["tv"] <= tv_goal and (z1_goal is None or r["z1"] <= z1_goal)
            out.append(f"| {std:g} | {label} | {fmt(r['tv'])} | ≤ {tv_goal:g} | {fmt(r['z1'])} | "
                       f"{'≤ ' + format(z1_goal, 'g') if z1_goal else '—'} | {'yes' if bounded else 'no'} | "
                       f"{'yes' if met else 'no'} |")
    out.append("")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, help="write the page here (default: stdout)")
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--quick", action="store_true", help="no layer scan")
    ap.add_argument("--smoke", action="store_true", help="section 2 only, 2 s, no scan (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        out: list[str] = []
        section_noise(out, 2.0, True)
        sys.stdout.write("\n".join(out) + "\n")
        return 0
    out = ["# Measurement noise and run warnings", "",
           f"Generated by `python benchmarks/study_noise.py{' --quick' if args.quick else ''} --t-end {args.t_end:g}"
           f"{' -o ' + str(args.output) if args.output else ''}`; do not edit by hand. The rules are in "
           "[method.md](method.md#measurement-noise).", ""]
    section_warnings(out)
    results = section_noise(out, args.t_end, args.quick)
    section_goals(out, results, args.t_end)
    text = "\n".join(out) + "\n"
    if args.output:
        args.output.write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

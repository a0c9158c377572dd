"""How often the sampled-data check says "ok" for a loop that diverges: the confusion table of
its verdict against sampled runs (issue 18).

For each of two specs with the `sampled` preset (Example 1 tracking, and Chua-Hartley with
D_max = 10), CASES random cases: x(0) uniform in [-X0, X0]^n, every c_i and every Gamma_i
scaled by its own log-uniform factor in [1/3, 3] (one runtime-gain build serves every case).
Each case declares the region x in [-s, s]^n, s = max(1.5, 1.25 max|x_i(0)|) (it holds x(0)),
the estimates' default boxes, and gets

  * the check's verdict on that region at those gains (fogen.checks.loop_jacobian.region_verdict,
    what `fogen verify` runs), and
  * a sampled run of T seconds through the emitted C from x(0) with zero estimates:
    diverged (stopped: non-finite, or a state beyond the bound), or bounded; bounded runs
    that left the declared box are counted apart.

A false "ok" is a verdict ok on a run that diverged. The table goes to docs/benchmarks.md
through `make bench`; it is a measurement, not a test.

    python benchmarks/sampled_check_confusion.py [--cases 200] [--t-end 20] [--smoke]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np

X0 = 2.5


def _specs():
    from fogen.core.resources import examples_dir
    from fogen.frontend.spec import load_spec, with_overrides

    ex = examples_dir()
    example1 = load_spec(str(ex / "paper_second_order_sampled.yaml"))
    chua = with_overrides(load_spec(str(ex / "chua_hartley.yaml")),
                          {"design.preset": "sampled", "design.D_max": 10}, "benchmark", {})
    return {"Example 1 tracking, preset sampled": example1, "Chua-Hartley, preset sampled (D_max 10)": chua}


def _build(spec):
    from fogen.codegen.pipeline import Build

    spec = dataclasses.replace(spec, design=dataclasses.replace(spec.design, runtime_gains=True))
    b = Build(spec)
    return b.derivation, b.code


def _case_gains(m, rng) -> dict[str, float]:
    gains = {}
    for i in range(1, m.n + 1):
        gains[f"c{i}"] = float(next(g.default for g in m.gains if g.name == f"c{i}")) * math.exp(rng.uniform(-1.1, 1.1))
    for i in range(1, m.n + 1):
        factor = math.exp(rng.uniform(-1.1, 1.1))
        for g in m.gains:
            if g.name.startswith(f"Gamma{i}_"):
                gains[g.name] = float(g.default) * factor
    return gains


def run(cases: int, t_end: float, seed: int = 7) -> list[str]:
    from fogen.checks.loop_jacobian import _Loop, region_verdict
    from fogen.design.model import OperatingRegion
    from fogen.simulation.simulate import simulate

    lines = []
    for label, spec in _specs().items():
        start = time.perf_counter()
        ctrl, code = _build(spec)
        m = ctrl.model
        loop = _Loop(ctrl)
        rng = np.random.default_rng(seed)
        counts = {(v, o): 0 for v in ("ok", "FAIL") for o in ("bounded", "left region", "diverged")}
        false_ok = []
        for k in range(cases):
            x0 = rng.uniform(-X0, X0, m.n)
            gains = _case_gains(m, rng)
            s = max(1.5, 1.25 * float(np.abs(x0).max()))
            region = dataclasses.replace(m.region, x=((-s, s),) * m.n,
                                         r=(max(-1.0, m.region.r[0]), min(1.0, m.region.r[1])))
            verdict = region_verdict(ctrl, 0.5, region=OperatingRegion(region.x, region.r, region.est),
                                     gains=gains, loop=loop)
            status = "ok" if verdict.worst <= 0.5 else "FAIL"
            plant = dataclasses.replace(m.simulation, x0=tuple(float(v) for v in x0),
                                        est0=(0,) * m.n_est, t_end=t_end)
            result = simulate(ctrl, code, t_end=t_end, mode="sampled", plant=plant, gains=gains,
                              progress=False, samples_only=True)
            xs = np.column_stack([result.column(x.name) for x in m.x])
            if result.stopped:
                outcome = "diverged"
            elif np.nanmax(np.abs(xs)) > s:
                outcome = "left region"
            else:
                outcome = "bounded"
            counts[status, outcome] += 1
            if status == "ok" and outcome == "diverged":
                false_ok.append(f"case {k}: x0 = {np.round(x0, 3).tolist()}, worst ratio {verdict.worst:.3g}")
            print(f"\r{label}: {k + 1}/{cases}", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
        wall = time.perf_counter() - start
        lines += [f"### {label}", "",
                  f"{cases} cases, {t_end:g} s sampled runs, x(0) in [-{X0:g}, {X0:g}]^{m.n}, c_i and Gamma_i "
                  f"scaled by log-uniform factors in [1/3, 3] ({wall:.0f} s)", "",
                  "| check verdict | bounded, inside the region | bounded, left the region | diverged |",
                  "| --- | --- | --- | --- |"]
        for v in ("ok", "FAIL"):
            lines.append(f"| {v} | {counts[v, 'bounded']} | {counts[v, 'left region']} | {counts[v, 'diverged']} |")
        lines += ["", f"false ok (verdict ok, run diverged): {len(false_ok)}"]
        lines += [f"- {f}" for f in false_ok[:10]]
        lines.append("")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=200)
    parser.add_argument("--t-end", type=float, default=20.0)
    parser.add_argument("--smoke", action="store_true", help="3 cases of 1 s (the tests run this)")
    args = parser.parse_args(argv)
    cases, t_end = (3, 1.0) if args.smoke else (args.cases, args.t_end)
    print("\n".join(run(cases, t_end)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The paper's simulation study as one import: `fogen paper` imports run_study from here.

A facade: the study lives in the modules of fogen.study (see its docstring for the
data flow); this module re-exports their public names and is the
`python -m fogen.study.paper` entry point.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from fogen.fractional.l1 import caputo_l1, caputo_l1_direct, l1_error_estimate, uniform_start
from fogen.study import StudyResult, analyse, run_deployable, run_study
from fogen.study.figures import FIGURES, FigureDef, FigureOut, draw_figure, parse_source, png_text
from fogen.study.metrics import (
    RIPPLE_WINDOW, ChaosCheck, chaos_check, divergence, last_quarter, max_abs, ripple, run_metrics, separation,
    state_norm, sweep_rows, total_variation_rate,
)
from fogen.study.readme import render_readme
from fogen.study.real_plant import REAL_PLANT_RUNS, RealPlantResult, analyse_real_plant, goal_line, run_real_plant
from fogen.study.rho import RHO_RUNS, RhoSeries, chain_rule_exprs, rho_analysis, theta_values
from fogen.study.runs import (
    CHUA, CHUA_T_UNCONTROLLED, EPS_MIN_MORE, EX1, EX1_TRACK, MODES, OUTSIDE_THEOREM_1, PROPOSED, QUICK_T_END,
    REFINE_H, RUNS, SOLVERS, SWEEP_A, SWEEP_H, VARIANT, Run, RunOutcome, horizon, prepare, run_by_id, run_spec,
)
from fogen.study.tables import Table, read_csv, sha256_file
from fogen.study.thresholds import (
    BAND_MAX, BOUNDED_MAX, CHAOS_DELTA, CHAOS_SEPARATION, RHO_RESOLVED, SMOOTH_TV, THRESHOLDS, UNSTABLE_GROWTH,
    ZERO_TOL,
)
from fogen.study.verdicts import FAILS, HOLDS, NOT_MEASURED, SOME, ClaimRow, claims_table

__all__ = [
    "BAND_MAX", "BOUNDED_MAX", "CHAOS_DELTA", "CHAOS_SEPARATION", "CHUA", "CHUA_T_UNCONTROLLED", "EPS_MIN_MORE",
    "EX1", "EX1_TRACK", "FAILS", "FIGURES", "HOLDS", "MODES", "NOT_MEASURED", "OUTSIDE_THEOREM_1", "PROPOSED",
    "QUICK_T_END", "REAL_PLANT_RUNS", "REFINE_H", "RHO_RESOLVED", "RHO_RUNS", "RIPPLE_WINDOW", "RUNS", "SMOOTH_TV", "SOLVERS", "SOME",
    "SWEEP_A", "SWEEP_H", "THRESHOLDS", "UNSTABLE_GROWTH", "VARIANT", "ZERO_TOL",
    "ChaosCheck", "ClaimRow", "FigureDef", "FigureOut", "RealPlantResult", "RhoSeries", "Run", "RunOutcome", "StudyResult", "Table",
    "analyse", "analyse_real_plant", "caputo_l1", "caputo_l1_direct", "chain_rule_exprs", "chaos_check", "claims_table", "divergence",
    "draw_figure", "horizon", "l1_error_estimate", "last_quarter", "max_abs", "parse_source", "png_text",
    "prepare", "read_csv", "render_readme", "rho_analysis", "ripple", "run_by_id", "run_metrics", "run_spec",
    "run_deployable", "run_real_plant", "run_study", "separation",
    "sha256_file", "state_norm", "sweep_rows", "theta_values", "total_variation_rate",
    "uniform_start",
]


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m fogen.study.paper", description="The paper's simulation study.")
    p.add_argument("-o", "--output", default="docs/paper")
    p.add_argument("--quick", action="store_true", help=f"cut every horizon to {QUICK_T_END:g} s")
    p.add_argument("--deployable", action="store_true", help="the long deployable runs into OUTPUT/deployable")
    p.add_argument("--real-plant", action="store_true", help="only the real-plant runs into OUTPUT/real_plant.md")
    args = p.parse_args(argv)
    if args.real_plant:
        plant = run_real_plant(Path(args.output), quick=args.quick)
        for g in plant.goals:
            print(f"real plant goal: {goal_line(g)}")
        print(f"fogen paper: wrote {plant.page}")
        return 0 if plant.ok else 1
    if args.deployable:
        study = run_deployable(Path(args.output) / "deployable", quick=args.quick)
    else:
        study = run_study(Path(args.output), quick=args.quick)
    for c in study.claims:
        print(f"claim {c.number}: {c.verdict}: {c.value}")
    for g in study.real_plant.goals if study.real_plant is not None else ():
        print(f"real plant goal: {goal_line(g)}")
    print(f"fogen paper: wrote {study.readme}")
    return 0 if study.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

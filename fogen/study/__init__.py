"""The paper's simulation study (section sec:simulation): `fogen paper`, `make paper`.

Data flows one way, one module per stage:

    runs.py        RUNS (data) --simulate_runs--> <out>/runs/<run>.csv
    tables.py      CSV files --read back--> Table (with the sha256 of the bytes read)
    loaded.py      Table --> LoadedRun: each CSV read once, complete or stopped (and when), its metrics once
    metrics.py     Table --> run_metrics, chaos check, sweep rows
    rho.py         Table + derived controller --> rho_{i-1} = CR_{i-1} - D^a alpha_{i-1}, resolved or not
    verdicts.py    metrics --> claims table (thresholds.py: the constants that decide)
    figures.py     CSV files --> <out>/figures/*.png (PNG text chunk "Source": CSV names + sha256)
    readme.py      all of it --> <out>/README.md (generated, never typed)

run_study() simulates and then calls analyse(); analyse() works from the CSV files on
disk only, so no figure and no number can come from stale data; it reads each file once
(one LoadedRun per run, whose table and metrics the figures and tables share), and it also writes
<out>/metrics.json (the numbers the README prints). fogen/study/paper.py re-exports
the public names (the CLI imports run_study from there).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fogen.core.files import write_atomic
from fogen.study.figures import FIGURES, FigureOut, draw_figure, drawable
from fogen.study.loaded import LoadedRun, load_run
from fogen.study.metrics import (
    ChaosCheck, chaos_check, chaos_metrics, deployable_rows, sampled_rows, sweep_rows,
)
from fogen.study.readme import render_readme
from fogen.study.rho import RHO_RUNS, rho_analysis, theta_values
from fogen.study.runs import DEPLOYABLE_RUNS, RUNS, Run, RunOutcome, prepare, run_by_id, run_spec, simulate_runs
from fogen.study.tables import Table
from fogen.study.thresholds import THRESHOLDS
from fogen.study.verdicts import GOALS, ClaimRow, claims_table, goal_rows

__all__ = ["StudyResult", "analyse", "run_study", "run_deployable"]


@dataclass
class StudyResult:
    out_dir: Path
    quick: bool
    runs: tuple[Run, ...]
    outcomes: dict[str, RunOutcome]
    metrics: dict[str, dict]
    claims: list[ClaimRow]
    sweep: list[dict]
    rho: dict[str, list[dict]]          # run id -> one RhoSeries.summary() (with "index") per rho_{i-1}
    chaos: ChaosCheck | None
    figures: list[FigureOut]
    sampled: list[dict] = field(default_factory=list)      # the paper's design sampled: onset, divergence
    deployable: list[dict] = field(default_factory=list)   # the deployable-variant table
    goals: list[dict] = field(default_factory=list)        # the deployable design's goals
    kind: str = "paper"                                    # paper | deployable (which README)
    real_plant: object = None                              # fogen.study.real_plant.RealPlantResult, if run
    readme: Path | None = None
    problems: list[str] = field(default_factory=list)
    loaded: dict[str, LoadedRun] = field(default_factory=dict)   # run id -> its CSV read once, status, metrics

    @property
    def ok(self) -> bool:
        return not self.problems


def run_study(out_dir: Path = Path("docs/paper"), quick: bool = False, runs: Sequence[Run] | None = None,
              progress: bool = True, real_plant: bool | None = None) -> StudyResult:
    """Simulate every run (runs.simulate_runs: one CSV per run under out_dir/runs), the
    real-plant section (fogen.study.real_plant: out_dir/real_plant.md; by default only with
    the default runs), then analyse(): metrics, figures, claims, metrics.json, README.md.
    quick cuts every horizon to QUICK_T_END (for tests: the verdicts are then not
    meaningful). A run that fails is recorded (README and StudyResult.problems); the others go on."""
    from fogen.study.real_plant import run_real_plant

    with_real_plant = runs is None if real_plant is None else real_plant
    runs = tuple(RUNS if runs is None else runs)
    outcomes = simulate_runs(Path(out_dir), runs, quick=quick, progress=progress)
    plant = run_real_plant(Path(out_dir), quick=quick, progress=progress) if with_real_plant else None
    study = analyse(out_dir, runs, quick=quick, outcomes=outcomes)
    if plant is not None:
        study.real_plant = plant
        study.problems += [f"real plant: {p}" for p in plant.problems]
    return study


def run_deployable(out_dir: Path = Path("docs/paper/deployable"), quick: bool = False,
                   runs: Sequence[Run] | None = None, progress: bool = True) -> StudyResult:
    """The long cells of the deployable table (600 s) and the 1e4 s goal runs
    (runs.DEPLOYABLE_RUNS) into out_dir: `fogen paper --deployable`."""
    runs = tuple(DEPLOYABLE_RUNS if runs is None else runs)
    outcomes = simulate_runs(Path(out_dir), runs, quick=quick, progress=progress)
    return analyse(out_dir, runs, quick=quick, outcomes=outcomes, kind="deployable")


def _collect(csv_dir: Path, runs: tuple[Run, ...], outcomes: dict[str, RunOutcome],
             problems: list[str]) -> dict[str, Path]:
    """The CSV file of every run that has one; the others are reported in problems."""
    csv_paths: dict[str, Path] = {}
    for run in runs:
        path = csv_dir / f"{run.id}.csv"
        out = outcomes.get(run.id)
        if out is not None and out.error:
            problems.append(f"{run.id}: {out.error}")
        elif path.exists():
            csv_paths[run.id] = path
            if out is None:
                outcomes[run.id] = RunOutcome(run, path)
        else:
            problems.append(f"{run.id}: no CSV ({path})")
            outcomes.setdefault(run.id, RunOutcome(run, None, error="no CSV"))
    return csv_paths


def _rho(tables: dict[str, Table], runs: tuple[Run, ...], problems: list[str]) -> tuple[dict, dict, dict]:
    """(run id -> (controller, true theta), run id -> rho summaries, run id -> RhoSeries list)
    for the RHO_RUNS present; the series are computed once (the rho figures draw them)."""
    ctrls, rho, series = {}, {}, {}
    for run_id in RHO_RUNS:
        if run_id not in tables:
            continue
        try:
            spec, ctrl = prepare(run_by_id(run_id, runs))
            theta = theta_values(spec.simulation)
            series[run_id] = rho_analysis(ctrl, theta, tables[run_id])
            ctrls[run_id] = (ctrl, theta)
            rho[run_id] = [s.summary() | {"index": s.index} for s in series[run_id]]
        except Exception as exc:          # reported, the rest of the study goes on
            series.pop(run_id, None)
            problems.append(f"rho analysis of {run_id}: {type(exc).__name__}: {exc}")
    return ctrls, rho, series


def _load(runs: tuple[Run, ...], csv_paths: dict[str, Path], outcomes: dict[str, RunOutcome], quick: bool,
          problems: list[str]) -> dict[str, LoadedRun]:
    """One LoadedRun per run with a CSV (loaded.load_run: the file read once); a file that
    cannot be read is reported and left out."""
    loaded = {}
    for run in runs:
        if run.id in csv_paths:
            try:
                loaded[run.id] = load_run(run, csv_paths[run.id], outcomes[run.id], quick)
            except Exception as exc:      # reported, the rest of the study goes on
                problems.append(f"{run.id}: {csv_paths[run.id].name}: {type(exc).__name__}: {exc}")
    return loaded


def _json_default(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.bool_):
        return bool(v)
    raise TypeError(type(v))


def analyse(out_dir: Path, runs: Sequence[Run] = RUNS, quick: bool = False,
            outcomes: dict[str, RunOutcome] | None = None, kind: str = "paper") -> StudyResult:
    """Everything after the simulations, from the CSV files in out_dir/runs: metrics,
    chaos check, rho analysis, figures (out_dir/figures), claims, metrics.json, README.md.
    Runs without a CSV are reported as missing. Each CSV is read once (loaded.load_run);
    without outcomes (the files alone), a run that ended before its horizon (runs.horizon,
    quick as given) is reported as stopped, with the time it stopped."""
    out_dir = Path(out_dir)
    runs = tuple(runs)
    outcomes = dict(outcomes or {})
    problems: list[str] = []
    csv_paths = _collect(out_dir / "runs", runs, outcomes, problems)

    loaded = _load(runs, csv_paths, outcomes, quick, problems)
    tables = {run_id: lr.table for run_id, lr in loaded.items()}
    metrics = {run_id: lr.metrics for run_id, lr in loaded.items()}

    chaos = None
    if "chua_uncontrolled" in tables and "chua_uncontrolled_perturbed" in tables:
        a, b = tables["chua_uncontrolled"], tables["chua_uncontrolled_perturbed"]
        chaos = chaos_check(a.t, a.X, b.t, b.X)
        metrics["chua_uncontrolled"].update(chaos_metrics(chaos))

    ctrls, rho, rho_series = _rho(tables, runs, problems)
    sweep = sweep_rows(tables, runs)

    figures = []
    ctx = {"ctrl": ctrls, "rho_series": rho_series, "sweep": sweep, "runs": runs}
    for fig_def in FIGURES:
        if not drawable(fig_def, set(tables), set(ctrls)):
            continue                      # its runs are missing: reported above
        try:
            figures.append(draw_figure(fig_def, tables, out_dir / "figures" / f"{fig_def.id}.png", ctx))
        except Exception as exc:          # reported, the other figures go on
            problems.append(f"figure {fig_def.id}: {type(exc).__name__}: {exc}")

    try:
        sampled = sampled_rows(tables, metrics, runs)
    except Exception as exc:              # reported, the rest of the study goes on
        problems.append(f"sampled rows: {type(exc).__name__}: {exc}")
        sampled = []
    by_id = {r.id: r for r in runs}
    d_max = {}
    for _, run_id, _ in GOALS:
        if run_id in metrics and run_id in by_id:
            spec_d_max = run_spec(by_id[run_id]).design.D_max
            d_max[run_id] = None if spec_d_max is None else float(spec_d_max)
    study = StudyResult(out_dir, quick, runs, outcomes, metrics, claims_table(metrics, runs),
                        sweep, rho, chaos, figures, sampled=sampled,
                        deployable=deployable_rows(metrics, runs), goals=goal_rows(metrics, d_max), kind=kind,
                        problems=problems, loaded=loaded)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "metrics.json", json.dumps(
        {"quick": quick, "kind": kind, "thresholds": {k: v for k, (v, _) in THRESHOLDS.items()}, "metrics": metrics,
         "rho": rho, "claims": [dataclasses.asdict(c) for c in study.claims], "sampled": sampled,
         "deployable": study.deployable, "goals": study.goals}, indent=1, sort_keys=True,
        default=_json_default) + "\n")
    study.readme = out_dir / "README.md"
    write_atomic(study.readme, render_readme(study))
    return study

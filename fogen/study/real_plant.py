"""The real-plant section of the study: measurement noise and actuator limits on the
deployable design (`fogen paper`, `fogen paper --real-plant`: <out>/real_plant.md and
<out>/real_plant.json).

Each plant runs with the `sampled` preset, h = REAL_PLANT_H, in the sampled mode (the
shipped step every h, u held), through the product's simulator (fogen.simulation.simulate
via runs.simulate_runs): measurement noise std in NOISE_STDS on every state
(simulation.noise, docs/method.md#measurement-noise) x actuator u_max in {none,
U_MAX_FRACTION of the noise-free unsaturated run's sup |u|} (actuator.u_max) x
design.saturation in SATURATIONS (only with u_max). The saturated runs also run for
LONG_T seconds without noise (not in --quick). Every number comes from the CSV files in
<out>/runs and their sidecars (the run warnings of fogen.simulation.diagnostics), read
back from disk; the goals (GOALS) are the issue's numbers, applied as they are.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from fogen.core.files import write_atomic
from fogen.simulation.outputs import sidecar_path
from fogen.study.loaded import LoadedRun, load_run
from fogen.study.runs import (
    CHUA, CHUA_SAMPLED, CHUA_SAMPLED_D_MAX, EX1_SAMPLED, NOISE_SEED, QUICK_T_END, U_MAX_FRACTION, Run, RunOutcome,
    _num, resolve_actuator, simulate_runs,
)
from fogen.study.tables import Table
from fogen.study.thresholds import BOUNDED_MAX
from fogen.study.verdicts import fmt, fmt_time

REAL_PLANT_H = 0.01
NOISE_STDS = (0.0, 1e-3, 1e-2)
SATURATIONS = {"clip": "clip", "auxiliary": "aux"}      # design.saturation -> run id suffix
LONG_T = 1e4
LONG_TEXT = "1e4"                # LONG_T as the page writes it
#: plant key -> (example, spec overrides, horizon [s], label)
PLANTS = {
    "ex1": (EX1_SAMPLED, (), 200.0, "Example 1 tracking, preset sampled"),
    "chua": (CHUA, CHUA_SAMPLED, 40.0, f"Chua-Hartley, preset sampled (D_max = {CHUA_SAMPLED_D_MAX})"),
}
MET, MISSED = "met", "MISSED"

# the goals (not the paper's claims; never tuned to agree)
NOISE_1E3_TV, NOISE_1E3_Z1 = 5.0, 0.02      # Example 1, std 1e-3: TV(u)/s and max |z1| over the last quarter
NOISE_1E2_TV = 25.0                          # Example 1, std 1e-2: TV(u)/s, and bounded
SATURATED_Z1 = 0.05                          # auxiliary over LONG_T: max |z1| (LQ) at most this and clip's
CHUA_Z1 = 0.01                               # Chua-Hartley, 40 s: max |z1| (LQ)


NO_GUARD_ID = "rp_chua_n0_noguard"     # Chua-Hartley, preset, region.guard: false


def base_id(plant: str, std: float) -> str:
    return f"rp_{plant}_n{_num(std)}"


def _runs() -> tuple[Run, ...]:
    runs = []
    for plant, (example, extra, t_end, label) in PLANTS.items():
        reference = base_id(plant, 0.0)
        for std in NOISE_STDS:
            common = dict(example=example, h=REAL_PLANT_H, mode="sampled", spec=extra, noise=std or None,
                          group="real_plant", variant=plant)
            what = f"{label}, h = {REAL_PLANT_H:g}, noise std {std:g}"
            runs.append(Run(base_id(plant, std), t_end=t_end, label=f"{what}, no u_max, {t_end:g} s", **common))
            runs += [Run(f"{base_id(plant, std)}_{tag}", t_end=t_end, u_max_of=reference, saturation=sat,
                         label=f"{what}, u_max = {U_MAX_FRACTION:.0%} of {reference}'s sup abs u, {sat}, "
                               f"{t_end:g} s", **common) for sat, tag in SATURATIONS.items()]
        runs += [Run(long_id(plant, sat), example, h=REAL_PLANT_H, mode="sampled", spec=extra,
                     t_end=LONG_T, u_max_of=reference, saturation=sat, group="real_plant", variant=plant,
                     full_only=True, label=f"{label}, h = {REAL_PLANT_H:g}, no noise, u_max = {U_MAX_FRACTION:.0%} "
                                           f"of {reference}'s sup abs u, {sat}, {LONG_TEXT} s")
                 for sat in SATURATIONS]
    # the guard's cost: the preset without it (where the loop leaves the region, the guard freezes the estimates)
    example, extra, t_end, label = PLANTS["chua"]
    runs.append(Run(NO_GUARD_ID, example, h=REAL_PLANT_H, mode="sampled", spec=(*extra, ("region.guard", False)),
                    t_end=t_end, group="real_plant", variant="chua",
                    label=f"{label}, region.guard: false, h = {REAL_PLANT_H:g}, noise std 0, no u_max, {t_end:g} s"))
    return tuple(runs)


def long_id(plant: str, saturation: str) -> str:
    return f"{base_id(plant, 0.0)}_{SATURATIONS[saturation]}_T{LONG_TEXT}"


REAL_PLANT_RUNS: tuple[Run, ...] = _runs()


@dataclass
class RealPlantResult:
    out_dir: Path
    quick: bool
    runs: tuple[Run, ...]
    rows: list[dict]
    goals: list[dict]
    page: Path | None = None
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def run_real_plant(out_dir: Path = Path("docs/paper"), quick: bool = False, runs: Sequence[Run] | None = None,
                   progress: bool = True) -> RealPlantResult:
    """Simulate the real-plant runs into out_dir/runs (--quick: the runs that are not
    full_only, cut to QUICK_T_END), then analyse_real_plant()."""
    runs = tuple(REAL_PLANT_RUNS if runs is None else runs)
    if quick:
        runs = tuple(r for r in runs if not r.full_only)
    outcomes = simulate_runs(Path(out_dir), runs, quick=quick, progress=progress)
    return analyse_real_plant(out_dir, runs, quick=quick, outcomes=outcomes)


def _sidecar(csv: Path) -> dict:
    path = sidecar_path(csv)
    return json.loads(path.read_text()) if path.exists() else {}


def run_row(loaded: LoadedRun, sidecar: dict, outcome: RunOutcome | None) -> dict:
    """One run's row: the study's run metrics (fogen.study.loaded: computed once), the saturated
    time fraction of the run warning `saturated` (0 without one), the warnings' kinds, diverged at
    (the last sample of a run that stopped before its horizon) and bounded (reached its horizon
    with every estimate's sup abs at most BOUNDED_MAX)."""
    run, m = loaded.run, loaded.metrics
    warnings = sidecar.get("warnings", [])
    sat = next((w["value"] for w in warnings if w["kind"] == "saturated"), 0.0)
    est = [[name, m[f"est_sup_{name}"]] for name in loaded.table.est_names]      # in the CSV's column order
    return dict(id=run.id, plant=run.variant, noise=run.noise or 0.0, u_max=run.u_max, saturation=run.saturation,
                t_end=loaded.planned_t_end, t_last=m["t_last"], u_tv_lq=m["u_tv_lq"], z1_lq=m["z1_lq"],
                u_sup=m["u_sup"], est_sup=est, saturated=sat if run.u_max is not None else None,
                warnings=[w["kind"] for w in warnings], diverged_at=loaded.t_stop,
                bounded=loaded.stopped is None and all(v <= BOUNDED_MAX for _, v in est),
                wall_time=outcome.wall_time if outcome is not None and outcome.wall_time else None)


def _goal(goal: str, runs: list[str], measured: str, ok: bool | None, why: str = "") -> dict:
    verdict = "reported" if ok is None and not why else why if ok is None else MET if ok else MISSED
    return dict(goal=goal, runs=runs, measured=measured, verdict=verdict)


def _measured(r: dict) -> str:
    return (f"TV(u)/s {fmt(r['u_tv_lq'])}, max abs z1 {fmt(r['z1_lq'])}, sup abs u {fmt(r['u_sup'])}, "
            f"sup abs estimate {fmt(max((v for _, v in r['est_sup']), default=None))}, "
            + (f"diverged at t = {fmt_time(r['diverged_at'])}" if r["diverged_at"] is not None
               else "bounded" if r["bounded"] else "not bounded") + f" ({fmt_time(r['t_last'])} s)"
            + (f"; warnings: {', '.join(r['warnings'])}" if r["warnings"] else ""))


def goal_rows(rows: list[dict], quick: bool) -> list[dict]:
    """The issue's goals on the rows present: met / MISSED (or why not measured)."""
    by_id = {r["id"]: r for r in rows}
    out = []
    missing = "not measured (--quick: the 1e4 s runs are in the full study only)" if quick else "not measured (run missing)"

    def have(*ids):
        return all(i in by_id for i in ids)

    r_id = base_id("ex1", 1e-3)
    g = (f"Example 1, preset, h = {REAL_PLANT_H:g}, noise std 1e-3, {PLANTS['ex1'][2]:g} s: TV(u)/s <= "
         f"{NOISE_1E3_TV:g} and max abs z1 (LQ) <= {NOISE_1E3_Z1:g}")
    if have(r_id):
        r = by_id[r_id]
        out.append(_goal(g, [r_id], _measured(r), r["u_tv_lq"] <= NOISE_1E3_TV and r["z1_lq"] <= NOISE_1E3_Z1
                         and r["diverged_at"] is None))
    else:
        out.append(_goal(g, [r_id], "-", None, "not measured (run missing)"))
    r_id = base_id("ex1", 1e-2)
    g = f"Example 1, preset, h = {REAL_PLANT_H:g}, noise std 1e-2, {PLANTS['ex1'][2]:g} s: TV(u)/s <= {NOISE_1E2_TV:g}, bounded"
    if have(r_id):
        r = by_id[r_id]
        out.append(_goal(g, [r_id], _measured(r), r["u_tv_lq"] <= NOISE_1E2_TV and r["bounded"]))
    else:
        out.append(_goal(g, [r_id], "-", None, "not measured (run missing)"))
    for plant in PLANTS:
        aux, clip = long_id(plant, "auxiliary"), long_id(plant, "clip")
        name = "Example 1" if plant == "ex1" else "Chua-Hartley"
        g = (f"{name}, preset, u_max = {U_MAX_FRACTION:.0%} of the unsaturated peak, auxiliary, {LONG_TEXT} s: bounded "
             f"(every estimate), max abs z1 (LQ) <= clip's and <= {SATURATED_Z1:g}")
        if have(aux, clip):
            a, c = by_id[aux], by_id[clip]
            out.append(_goal(g, [aux, clip], f"auxiliary: {_measured(a)}; clip: max abs z1 {fmt(c['z1_lq'])}",
                             a["bounded"] and a["z1_lq"] <= c["z1_lq"] and a["z1_lq"] <= SATURATED_Z1))
            out.append(_goal(f"{name}, clip alone, {LONG_TEXT} s (no goal: reported)", [clip], _measured(c), None))
        else:
            out.append(_goal(g, [aux, clip], "-", None, missing))
    r_id = base_id("chua", 0.0)
    g = f"Chua-Hartley, preset, h = {REAL_PLANT_H:g}, {PLANTS['chua'][2]:g} s: max abs z1 (LQ) <= {CHUA_Z1:g}"
    if have(r_id):
        r = by_id[r_id]
        out.append(_goal(g, [r_id], _measured(r), r["z1_lq"] <= CHUA_Z1 and r["diverged_at"] is None))
    else:
        out.append(_goal(g, [r_id], "-", None, "not measured (run missing)"))
    if have(NO_GUARD_ID):
        out.append(_goal(f"Chua-Hartley, preset with region.guard: false, {PLANTS['chua'][2]:g} s (no goal: reported, "
                         "against the row above: what the guard costs where the loop leaves the region)",
                         [NO_GUARD_ID], _measured(by_id[NO_GUARD_ID]), None))
    return out


def analyse_real_plant(out_dir: Path, runs: Sequence[Run] = REAL_PLANT_RUNS, quick: bool = False,
                       outcomes: dict[str, RunOutcome] | None = None) -> RealPlantResult:
    """Rows, goals, real_plant.json and real_plant.md from the CSV files in out_dir/runs."""
    out_dir = Path(out_dir)
    csv_dir = out_dir / "runs"
    outcomes = dict(outcomes or {})
    problems, rows = [], []
    tables: dict[str, Table] = {}         # each CSV read once; the saturated runs' u_max from their reference's
    for run in runs:
        out = outcomes.get(run.id)
        path = csv_dir / f"{run.id}.csv"
        if out is not None and out.error:
            problems.append(f"{run.id}: {out.error}")
            continue
        if not path.exists():
            problems.append(f"{run.id}: no CSV ({path})")
            continue
        try:
            run = resolve_actuator(run, csv_dir, tables)
            loaded = load_run(run, path, out if out is not None else RunOutcome(run, path), quick)
            tables[run.id] = loaded.table
            rows.append(run_row(loaded, _sidecar(path), out))
        except Exception as exc:          # reported, the other rows go on
            problems.append(f"{run.id}: {type(exc).__name__}: {exc}")
    result = RealPlantResult(out_dir, quick, tuple(runs), rows, goal_rows(rows, quick), problems=problems)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "real_plant.json", json.dumps(
        {"quick": quick, "h": REAL_PLANT_H, "noise_stds": list(NOISE_STDS), "noise_seed": NOISE_SEED,
         "u_max_fraction": U_MAX_FRACTION, "bounded_max": BOUNDED_MAX, "rows": rows, "goals": result.goals,
         "problems": problems}, indent=1, sort_keys=True) + "\n")
    result.page = out_dir / "real_plant.md"
    write_atomic(result.page, render_page(result))
    return result


# -- the page -------------------------------------------------------------------------------

METHOD = "../method.md"          # docs/method.md, from docs/paper/real_plant.md
RUN_COLUMNS = ("run", "plant", "noise std", "u_max", "saturation", "T [s]", "TV(u)/s (LQ)", "max abs z1 (LQ)",
               "sup abs u", "sup abs estimates", "saturated (time)", "diverged at", "warnings", "wall [s]")


def md_row(cells) -> str:
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def _estimates(est: list) -> str:
    return ", ".join(f"{name} {fmt(v)}" for name, v in est)


def row_cells(r: dict) -> list[str]:
    return [r["id"], r["plant"], f"{r['noise']:g}", "-" if r["u_max"] is None else f"{r['u_max']:g}",
            r["saturation"] or "-", f"{r['t_end']:g}", fmt(r["u_tv_lq"]), fmt(r["z1_lq"]), fmt(r["u_sup"]),
            _estimates(r["est_sup"]), "-" if r["saturated"] is None else f"{100 * r['saturated']:.3g} %",
            fmt_time(r["diverged_at"]) if r["diverged_at"] is not None else "bounded" if r["bounded"] else "not bounded",
            ", ".join(r["warnings"]) or "none", "-" if r["wall_time"] is None else f"{r['wall_time']:.1f}"]


def goal_line(g: dict) -> str:
    return f"{g['verdict']}: {g['goal']}: {g['measured']}"


def render_page(result: RealPlantResult) -> str:
    """real_plant.md: setup, the goals (met / MISSED) and one row per run."""
    u_max = {}
    for r in result.rows:
        if r["u_max"] is not None:
            u_max.setdefault(r["plant"], r["u_max"])
    L = ["# Real plant: measurement noise and actuator limits", "",
         "Generated by `fogen paper` (`make paper`; this page alone: `fogen paper --real-plant`) from the CSV files "
         "in `runs/` and their sidecar JSON files (not committed), through `fogen/study/real_plant.py`; do not edit by "
         "hand. The numbers are also in `real_plant.json`. The rest of the study: [README.md](README.md).", ""]
    if result.quick:
        L += [f"**Quick mode**: every horizon cut to {QUICK_T_END:g} s and the {LONG_TEXT} s runs left out. The "
              "verdicts below are NOT meaningful.", ""]
    if result.problems:
        L += ["**Problems in this study run:**", ""] + [f"- {p}" for p in result.problems] + [""]
    plants = "; ".join(f"`{key}`: {label}, `examples/{example}`"
                       + "".join(f", `{k}: {v}`" for k, v in extra) + f", {t_end:g} s"
                       for key, (example, extra, t_end, label) in PLANTS.items())
    L += ["The deployable design (`design.preset: sampled`) against a sensor and an actuator. Every run is "
          f"sampled at h = {REAL_PLANT_H:g} in the sampled mode (`<name>_step` every h, u held, the plant "
          "integrated between samples: `fogen.simulation.simulate`, the emitted C). Plants: " + plants + ".", "",
          f"- Measurement noise: `simulation.noise` std in {{{', '.join(f'{s:g}' for s in NOISE_STDS)}}} on every "
          f"state, seed {NOISE_SEED}, no quantiser ([docs/method.md#measurement-noise]({METHOD}#measurement-noise)); "
          "the design rules that read the noise (the noise-aware boundary layer) see it, so each noise level is "
          "its own build.",
          f"- Actuator: `actuator.u_max` = {U_MAX_FRACTION:.0%} of sup abs u of the plant's noise-free run without "
          "u_max (one actuator per plant, the same at every noise level; 4 significant digits): "
          + (", ".join(f"{p} {v:g}" for p, v in u_max.items()) or "none measured") + ". With it, "
          f"`design.saturation` `clip` or `auxiliary` ([docs/method.md#actuator-limits]({METHOD}#actuator-limits)).",
          f"- The saturated noise-free runs also run for {LONG_TEXT} s (full study only; the wall column says how "
          "long each took).", "",
          "LQ: over the last quarter of the run. TV(u)/s: total variation of u per second. sup abs: over the whole "
          "run. Saturated (time): the fraction of the run with abs u at u_max, the value of the run warning "
          "`saturated` (`Result.warnings`, the CSV's sidecar; docs/method.md#run-warnings), 0 without it. Diverged at: "
          "the time of the last sample of a run that stopped before its horizon (`fogen/study/loaded.py`: the "
          "simulator stops a run at the first node with some abs x_i > 1e8 or a value not finite); bounded: the run reached "
          f"its horizon with every estimate's sup abs at most {BOUNDED_MAX:g} (`BOUNDED_MAX`). Warnings: the kinds of "
          "the run warnings.", "",
          "## Goals", "",
          "The issue's goals, applied to the runs as measured (constants in `fogen/study/real_plant.py`, not tuned).", "",
          md_row(["goal", "runs", "measured", "verdict"]), md_row(["---"] * 4)]
    L += [md_row([g["goal"], ", ".join(g["runs"]), g["measured"], f"**{g['verdict']}**"]) for g in result.goals]
    L += ["", "## Runs", "", md_row(RUN_COLUMNS), md_row(["---"] * len(RUN_COLUMNS))]
    L += [md_row(row_cells(r)) for r in result.rows]
    if not result.rows:
        L.append("| (no run present) |" + " |" * (len(RUN_COLUMNS) - 1))
    return "\n".join(L).rstrip() + "\n"

"""`fogen tune`: optuna TPE over design gains, each trial scored on a small robustness sweep.

For a trial with design values g, and the robustness samples s_1..s_M (drawn once from
SPACE.yaml's `robustness`, the same for every trial: common random numbers), run the
cases g + s_j on the executor in parallel and score

    J_j = tracking * z1_last_quarter_j + tv_u * tv_u_rate_j + sup_u * sup_u_j   (sample j reached t_end)
    J_j = divergence                                              (sample j diverged or failed)
    J   = mean_j J_j   (or max_j J_j with aggregate: max)

z1_last_quarter: max |z1| over the last quarter; tv_u_rate: total variation of u per
second over the last quarter; sup_u: max |u| over the run (fogen/simulation/metrics.py).

Every trial runs on the evaluator's runtime-gain build (one per h and worker,
docs/method.md#runtime-gains). A quantity derived from the gains is derived again per
trial by the spec's reader: with boundary_layer: auto, eps_inf from the trial's D_max, h
and k0 = c_1 + ... + c_n, which keeps the sampled loop's fast mode at lambda*/2; a trial
where no such eps_inf exists is an error row and scores `divergence`.

Reproducible and resumable: the study lives in DIR/study.db (SQLite); trial k's
suggestion uses a TPE sampler seeded with sha256(seed, k) and the k complete trials
before it, so a run stopped and resumed gives the same trials as one that was not
stopped (a trial cut off mid-way is marked failed, which TPE ignores, and asked again). Suggested floats are rounded to 6 significant digits before they are run (the
values run are the values recorded and written). `--trials N` is the total number of
complete trials the study should have.

Trial 0 of a new study is the spec's own design (its value of every searched quantity, enqueued
unrounded; a quantity the spec has no value of on the search's scale, e.g. a Gamma_i that is not
a multiple of I, keeps the spec's), so best.yaml is never worse than the start on the tuning
samples. A study in which no sample of any trial could run (every row an error: t_end below h,
a broken compiler) fails (TuneFailed, exit 1) with trials.csv and without best.yaml.

Outputs: DIR/best.yaml (the spec with the best trial's values, named `<name>_tuned` so that its
build does not replace the original's; `fogen build` takes it), DIR/trials.csv, DIR/history.png
and DIR/importances.png (optuna's matplotlib plots), and DIR/tune.json, which marks the
folder as this study's: a folder that is not (another spec's study, a foreign study.db,
anything else) is refused (fogen/sweep/tune_folder.py).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import yaml

from fogen.core.files import make_output_dir, replace_atomically, save_figure, write_atomic
from fogen.core.errors import EXIT_VERIFY_FAILED, FogenError
from fogen.design.model import build_model
from fogen.frontend.spec import PlantSpec, parse_spec
from fogen.sweep.cases import Case
from fogen.sweep.config import SearchParameter, SpaceConfig
from fogen.sweep.evaluate import Evaluator, Row
from fogen.sweep.executors import Executor
from fogen.sweep.progress import Progress
from fogen.sweep.quantities import spec_value
from fogen.sweep.run import distinct
from fogen.sweep.tune_folder import claim as claim_tune_folder

TUNE_METRICS = ("z1_last_quarter", "tv_u_rate", "sup_u", "diverged_at")
_DIGITS = 6
START = "fogen_start"               # user attribute of the enqueued trial 0: the spec's own design
TUNED_SUFFIX = "_tuned"             # best.yaml's name: <name>_tuned
_MAX_NAME = 40                      # the spec reader's longest name


class TuneFailed(FogenError):
    """No trial of the study could run: nothing to choose a best from (exit 1)."""

    exit_code = EXIT_VERIFY_FAILED


@dataclass
class TuneOutcome:
    out_dir: Path
    best_value: float
    best_params: dict[str, float]
    best_trial: int
    trials: int                      # complete trials in the study
    run_now: int                     # trials run by this call
    summary: str
    written: list[Path]


def sample_score(row: Row, space: SpaceConfig) -> float:
    """J_j of one robustness sample (see the module docstring)."""
    obj = space.objective
    if row.status != "ok":
        return obj.divergence
    z1, tv, su = row.metric("z1_last_quarter"), row.metric("tv_u_rate"), row.metric("sup_u")
    if not (math.isfinite(z1) and math.isfinite(tv) and math.isfinite(su)):
        return obj.divergence
    return obj.tracking * z1 + obj.tv_u * tv + obj.sup_u * su


def trial_score(rows: list[Row], space: SpaceConfig) -> float:
    scores = [sample_score(r, space) for r in rows]
    return max(scores) if space.objective.aggregate == "max" else math.fsum(scores) / len(scores)


def _round(value: float) -> float:
    return float(f"{value:.{_DIGITS}g}")


def _suggest(trial, param: SearchParameter) -> float:
    if param.choices:
        return float(trial.suggest_categorical(param.name, list(param.choices)))
    return _round(trial.suggest_float(param.name, param.low, param.high, log=param.log))


def start_values(spec: PlantSpec, space: SpaceConfig) -> dict[str, float]:
    """The spec's own value of each searched quantity that has one (trial 0's design)."""
    values = {p.name: spec_value(p.quantity, spec) for p in space.search}
    return {name: float(v) for name, v in values.items() if v is not None}


def _in_space(param: SearchParameter, value: float) -> bool:
    return value in param.choices if param.choices else param.low <= value <= param.high


def tuned_name(name: str) -> str:
    """best.yaml's spec name: <name>_tuned (the name cut so that it stays a valid spec name)."""
    return name[:_MAX_NAME - len(TUNED_SUFFIX)] + TUNED_SUFFIX


def _seed(seed: int, k: int) -> int:
    return int.from_bytes(hashlib.sha256(f"fogen-tune:{seed}:{k}".encode()).digest()[:4], "big")


def _space_fingerprint(space: SpaceConfig, ev: Evaluator, samples: list[dict]) -> str:
    data = {"context": ev.context(), "objective": vars(space.objective), "seed": space.seed,
            "search": [[p.name, p.low, p.high, p.log, list(p.choices)] for p in space.search],
            "samples": samples}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def run_tune(spec: str | os.PathLike[str], space: SpaceConfig, trials: int, out_dir: str | os.PathLike[str],
             executor: Executor, *, plots: bool = True, progress: bool | None = None, stream=None) -> TuneOutcome:
    import optuna

    if trials < 1:
        raise FogenError(f"--trials must be >= 1, got {trials}")
    ev = Evaluator(spec, t_end=space.t_end, metrics=TUNE_METRICS, mode=space.mode)
    samples = space.robustness.cases() if space.robustness is not None else [{}]
    fingerprint = _space_fingerprint(space, ev, samples)
    name = f"fogen-tune-{ev.spec().name}"
    out_dir = make_output_dir(out_dir)
    claim_tune_folder(out_dir, name, fingerprint)              # a foreign folder or study.db: refused
    storage = f"sqlite:///{(out_dir / 'study.db').resolve()}"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name=name, storage=storage, direction="minimize", load_if_exists=True)
    saved = study.user_attrs.get("fogen_space")
    if saved is None:
        study.set_user_attr("fogen_space", fingerprint)
    elif saved != fingerprint:
        raise FogenError(f"{out_dir / 'study.db'}: the study there was made for another spec, search space, "
                         "robustness sweep or objective: choose another -o")
    from optuna.trial import TrialState

    for stale in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study.tell(stale.number, state=TrialState.FAIL)          # left by a run that was stopped
    complete = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    todo = max(0, trials - complete)
    start = start_values(ev.spec(), space)
    fixed = {p.name: start[p.name] for p in space.search if p.name in start and _in_space(p, start[p.name])}
    waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))   # trial 0 enqueued, never asked
    if complete == 0 and todo and not waiting:           # trial 0 (again, if a stopped run left it failed)
        study.enqueue_trial(fixed, user_attrs={START: True})
    chunk = max(1, math.ceil(len(samples) / max(1, executor.workers)))
    bar = Progress(todo, "fogen tune", stream=stream, enabled=progress)
    for done in range(todo):
        study.sampler = optuna.samplers.TPESampler(seed=_seed(space.seed, complete + done))   # trial k's seed
        trial = study.ask()
        if trial.user_attrs.get(START):                  # the spec's own values, unrounded
            for p in space.search:
                if p.name in fixed:
                    _suggest(trial, p)                   # records the enqueued value in the study
            design = dict(start)
        else:
            design = {p.name: _suggest(trial, p) for p in space.search}
        cases = [Case.of({**sample, **design}) for sample in samples]
        by_hash = {row.case_hash: row for row in executor.imap(ev, distinct(cases), chunk)}
        rows = [by_hash[c.hash] for c in cases]
        value = trial_score(rows, space)
        trial.set_user_attr("values", design)
        trial.set_user_attr("diverged", sum(r.status != "ok" for r in rows))
        trial.set_user_attr("ran", sum(r.status != "error" for r in rows))
        trial.set_user_attr("error", next((r.message for r in rows if r.status == "error"), ""))
        trial.set_user_attr("samples", [[r.case_hash[:16], sample_score(r, space)] for r in rows])
        study.tell(trial, value)
        bar.update(done + 1, f"best {study.best_value:.4g}")
    finished = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not any(t.user_attrs.get("ran", 1) for t in finished):
        write_trials_csv(study, space, out_dir / "trials.csv")
        bar.close(f"fogen tune: {len(finished)} trials ({todo} run now, {len(samples)} samples each) on "
                  f"{executor.name} in {bar.elapsed():.1f} s: none could run -> {out_dir / 'trials.csv'}")
        raise TuneFailed(f"no trial could run: every sample of the {len(finished)} trials failed before its loop "
                         f"started, so there is no best.yaml; the last trial's first error: "
                         f"{finished[-1].user_attrs.get('error', '')}")
    best = study.best_trial
    best_values = {k: float(v) for k, v in best.user_attrs["values"].items()}
    written = [write_best_spec(ev, best_values, out_dir / "best.yaml",
                               f"best of {len(study.trials)} trials: #{best.number}, objective {best.value:.6g}")]
    written.append(write_trials_csv(study, space, out_dir / "trials.csv"))
    if plots:
        written += plot_study(study, out_dir)
    complete = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    line = (f"fogen tune: {complete} trials ({todo} run now, {len(samples)} samples each) on {executor.name} in "
            f"{bar.elapsed():.1f} s: best #{best.number} objective {best.value:.6g} "
            f"({', '.join(f'{k} = {v:g}' for k, v in best_values.items())}) -> {out_dir / 'best.yaml'}")
    bar.close(line)
    return TuneOutcome(out_dir, float(best.value), best_values, best.number, complete, todo, line, written)


def best_spec_data(spec_text: str, values: dict[str, float]) -> dict:
    """The spec as plain YAML data with the design values (and h: simulation.h and, if the spec
    gives it, integrator.h) set, named tuned_name(name)."""
    data = yaml.safe_load(spec_text)
    data["name"] = tuned_name(str(data["name"]))
    design = data["design"]
    for name, value in sorted(values.items()):
        kind, _, rest = name.partition("[")
        index = int(rest.rstrip("]")) if rest else None
        if kind in ("c", "lambda"):
            design[kind][index] = value
        elif kind == "Gamma":
            design["Gamma"][index] = value                 # Gamma_i = value * I
        elif kind in ("eta", "a", "D_max"):
            design[kind] = value
        elif kind == "h":
            data["simulation"]["h"] = value
            if isinstance(data.get("integrator"), dict) and "h" in data["integrator"]:
                data["integrator"]["h"] = value
        else:
            raise FogenError(f"internal: {name} is not a design quantity")
    return data


def write_best_spec(ev: Evaluator, values: dict[str, float], path: Path, note: str) -> Path:
    """best.yaml: the spec with the tuned values, checked by the spec parser before it is written."""
    data = best_spec_data(ev.spec_text, values)
    header = (f"# Tuned by `fogen tune` from {ev.source} (spec {ev.spec().name}): {note}.\n"
              f"# Tuned values: {', '.join(f'{k} = {v!r}' for k, v in sorted(values.items()))}.\n")
    text = header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    build_model(parse_spec(text, source=str(path)))     # reader and rules: fail loudly rather than write a bad spec
    write_atomic(path, text)
    return path


def write_trials_csv(study, space: SpaceConfig, path: Path) -> Path:
    import csv

    names = [p.name for p in space.search]

    def write(fh):
        w = csv.writer(fh)
        w.writerow(["trial", "state", "objective", "diverged_samples", *names])
        for t in study.trials:
            values = t.user_attrs.get("values", {})
            w.writerow([t.number, t.state.name, "" if t.value is None else repr(t.value),
                        t.user_attrs.get("diverged", ""), *(repr(values[n]) if n in values else "" for n in names)])

    replace_atomically(path, write, text=True)
    return path


def plot_study(study, out_dir: Path) -> list[Path]:
    """optuna's matplotlib plots: optimisation history, parameter importances (when at least
    two complete trials vary)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    written = []
    # rc_context: optuna's plots switch the global matplotlib style; restore it afterwards
    with warnings.catch_warnings(), matplotlib.rc_context():
        warnings.simplefilter("ignore")          # optuna marks its matplotlib plots experimental
        ax = ovm.plot_optimization_history(study)
        ax.figure.tight_layout()
        save_figure(ax.figure, out_dir / "history.png", dpi=100)
        plt.close(ax.figure)
        written.append(out_dir / "history.png")
        try:
            ax = ovm.plot_param_importances(study, evaluator=_importance_evaluator())
        except (ValueError, RuntimeError, ImportError, ZeroDivisionError):
            return written                       # too few trials, or no spread to attribute
        ax.figure.tight_layout()
        save_figure(ax.figure, out_dir / "importances.png", dpi=100)
        plt.close(ax.figure)
        written.append(out_dir / "importances.png")
    return written


def _importance_evaluator():
    """PED-ANOVA where optuna has it (no scikit-learn needed), else optuna's default."""
    try:
        from optuna.importance import PedAnovaImportanceEvaluator
    except ImportError:
        return None
    return PedAnovaImportanceEvaluator()

"""`fogen sweep`: sample the cases, run those without a row, write results, plots, summary."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from fogen.core.errors import FogenError
from fogen.core.files import write_atomic
from fogen.sweep.cases import Case
from fogen.sweep.config import SweepConfig
from fogen.sweep.evaluate import STATUSES, Evaluator
from fogen.sweep.executors import Executor
from fogen.sweep.progress import Progress
from fogen.sweep.results import ResultStore


@dataclass
class SweepOutcome:
    out_dir: Path
    records: list[dict]             # one per case, in case order
    value_columns: list[str]
    metric_columns: list[str]
    resumed: int                    # distinct cases that already had a row
    evaluated: int                  # distinct cases run now
    seconds: float
    summary: str                    # the final line
    written: list[Path]

    def count(self, status: str) -> int:
        return sum(1 for r in self.records if r["status"] == status)


def distinct(cases: list[Case]) -> list[Case]:
    """The cases with repeated hashes dropped (first kept): a repeated case runs once."""
    seen: set[str] = set()
    out = []
    for case in cases:
        if case.hash not in seen:
            seen.add(case.hash)
            out.append(case)
    return out


def run_sweep(spec: str | os.PathLike[str], config: SweepConfig, out_dir: str | os.PathLike[str],
              executor: Executor, *, resume: bool = False, csv: bool = False, plots: bool = True,
              chunk: int = 1, progress: bool | None = None, stream=None, evaluator: Evaluator | None = None,
              on_row=None) -> SweepOutcome:
    """Run the sweep; `on_row(row, done)` is called after each new row (tests use it)."""
    out_dir = Path(out_dir)
    ev = evaluator or Evaluator(spec, t_end=config.t_end, metrics=config.metrics, chatter=config.chatter,
                                mode=config.mode)
    cases = [Case.of(values) for values in config.sampling.cases()]
    describe = {"spec": ev.source, "sweep": config.source, "sampling": config.sampling.method,
                "N": config.sampling.n, "seed": config.sampling.seed,
                "parameters": {p.name: p.domain.describe() for p in config.sampling.parameters}}
    store = ResultStore(out_dir, ev.context(), describe, resume=resume)
    unique = distinct(cases)
    todo = [case for case in unique if not store.done(case)]
    resumed = len(unique) - len(todo)
    retried = sum(case.hash in store.retry for case in todo)
    values = list(config.sampling.names)
    metrics = ev.metric_columns()
    if not todo and store.written(cases, values, metrics, csv=csv) and \
            (not plots or (out_dir / "summary.md").is_file()):
        line = (f"fogen sweep: {len(cases)} cases ({resumed} resumed, 0 run): nothing left to run, the results in "
                f"{out_dir} are up to date (nothing written)")
        Progress(0, "fogen sweep", stream=stream, enabled=progress).close(line)
        return SweepOutcome(out_dir, store.records(cases), values, metrics, resumed, 0, 0.0, line, [])
    bar = Progress(len(todo), "fogen sweep", stream=stream, enabled=progress)
    counts = dict.fromkeys(STATUSES, 0)
    done = 0
    try:
        for row in executor.imap(ev, todo, chunk):
            if store.add(row):
                done += 1
                counts[row.status] += 1
                if on_row is not None:
                    on_row(row, done)
            bar.update(done, f"({counts['diverged']} diverged)")
    finally:
        store.flush()
    missing = [case for case in todo if not store.done(case)]
    if missing:
        raise FogenError(f"internal: {len(missing)} cases came back without a row (first {missing[0]!r})")
    records = store.finish(cases, values, metrics, csv=csv)
    written = [out_dir / "results.parquet"] + ([out_dir / "results.csv"] if csv else [])
    statuses = [r["status"] for r in records]
    notes = [f"spec `{ev.source}` (sha256 {ev.spec_hash[:12]}), sweep `{config.source}`: "
             f"{config.sampling.method} sampling" + (f", N = {config.sampling.n}, seed {config.sampling.seed}"
                                                     if config.sampling.n else ""),
             f"t_end = {ev.horizon:g} s; metrics over the last quarter are NaN for diverged runs"]
    if plots:
        from fogen.sweep.plots import plot_sweep, summary_markdown

        axes = [(p.name, p.domain.values) for p in config.sampling.grid_axes]
        written += plot_sweep(records, values, metrics, out_dir / "plots", axes)
        write_atomic(out_dir / "summary.md", summary_markdown(records, values, metrics,
                                                              f"Sweep of {Path(ev.source).name}", notes))
        written.append(out_dir / "summary.md")
    seconds = bar.elapsed()
    again = f", {retried} of them again after an error" if retried else ""
    line = (f"fogen sweep: {len(cases)} cases ({resumed} resumed, {len(todo)} run{again}) on {executor.name} in "
            f"{seconds:.1f} s: {', '.join(f'{statuses.count(s)} {s}' for s in STATUSES)} "
            f"-> {out_dir / 'results.parquet'}")
    bar.close(line)
    return SweepOutcome(out_dir, records, values, metrics, resumed, len(todo), seconds, line, written)

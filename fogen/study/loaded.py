"""One run of the study, loaded once: its CSV read (one read of the file), whether it
reached its horizon, and its metrics computed once.

analyse() builds one LoadedRun per run with a CSV and hands their tables and metrics to
the chaos check, the rho analysis, the figures and the tables; nothing reads a CSV again.

A run is "stopped" when it ended before its planned horizon (runs.horizon: the spec's
t_end, QUICK_T_END in quick mode): divergence, a step the solver could not take, a process
that wrote a shorter file. The reason is the simulator's (RunOutcome.stopped, or the CSV's
sidecar <csv>.json when analyse() works from the files alone and the sidecar describes
this file), else the measured end: "ended at t = ... before its t_end = ...".
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from fogen.study.metrics import run_metrics
from fogen.study.runs import Run, RunOutcome, horizon, run_spec
from fogen.study.tables import Table

COMPLETE, STOPPED = "complete", "stopped"


@dataclass
class LoadedRun:
    run: Run
    table: Table
    planned_t_end: float | None     # the horizon the run was meant to reach
    stopped: str | None             # why it ended before planned_t_end (None: it did not)
    metrics: dict                   # run_metrics(table, planned_t_end), stopped_early = 1.0 when stopped

    @property
    def t_last(self) -> float:
        return float(self.table.t[-1])

    @property
    def status(self) -> str:
        return STOPPED if self.stopped else COMPLETE

    @property
    def t_stop(self) -> float | None:
        """The time of its last sample if it stopped, else None."""
        return self.t_last if self.stopped else None


def sidecar_stopped(path: Path, table: Table) -> str | None:
    """The simulator's stop reason from the CSV's sidecar <csv>.json, if the sidecar exists and
    describes this file (same number of rows and last time); otherwise None."""
    from fogen.simulation.outputs import sidecar_path

    try:
        side = json.loads(sidecar_path(path).read_text())
        same = int(side["rows"]) == table.data.shape[0] and float(side["t_end"]) == float(table.t[-1])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return side.get("stopped") if same else None


def planned_horizon(run: Run, quick: bool) -> float:
    """The horizon simulate_runs gives the run (runs.horizon of its spec)."""
    return horizon(run, run_spec(run), quick)


def load_run(run: Run, path: Path, outcome: RunOutcome, quick: bool = False) -> LoadedRun:
    """Read the run's CSV once, decide whether it stopped, compute its metrics once. The
    outcome of a simulation (planned_t_end set) is taken as it is; otherwise the planned
    horizon comes from the run's spec and the reason from the sidecar. `outcome` is updated
    (planned_t_end, stopped) so the README reports what the files say."""
    table = Table.load(path)
    simulated = outcome.planned_t_end is not None
    planned = outcome.planned_t_end if simulated else planned_horizon(run, quick)
    metrics = run_metrics(table, planned)
    reason = outcome.stopped if simulated else sidecar_stopped(path, table)
    if reason is None and metrics.get("stopped_early"):
        reason = f"ended at t = {float(table.t[-1]):.6g} before its t_end = {planned:g}"
    if reason:
        metrics["stopped_early"] = 1.0
    outcome.planned_t_end, outcome.stopped = planned, reason
    return LoadedRun(run, table, planned, reason, metrics)

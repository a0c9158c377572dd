"""The evaluator: one case -> one closed-loop run -> one Row of metrics.

Interface (what executors, results and tuning rely on):

    ev = Evaluator(spec_path, t_end=None, metrics=METRICS, chatter=Chatter(), mode="sampled")
    ev = Evaluator.from_text(spec_text, source="<string>", ...)    the same from YAML text
    ev.run(case) -> Row          never raises for a diverged run (Row.diverged_at is set), nor for a
                                 case the spec's reader refuses (status error, its message)
    ev.design_key(case) -> str   runs with equal keys share one controller build (here: equal h)
    ev.context() -> dict         what a Row depends on besides the case (resume checks it)
    ev.metric_columns() -> list  the metric columns every Row has, in order
    pickle.dumps(ev)             small: the spec text and settings, never compiled code

One runtime-gain build (docs/method.md#runtime-gains) per h: the case's values are set
on the spec (fogen.sweep.quantities.apply_values, validated by the spec's reader, which
also derives eps_inf of boundary_layer: auto | adaptive from the case's D_max, h and
k0 = c_1 + ... + c_n), the case's gains are read off that spec's model in the layout
<NAME>_GAIN_*, and the emitted C simulation driver (fogen.simulation.simulate, mode
sampled by default: the shipped <name>_step with u held; or joint) runs the controller
built once for the spec at the case's h with those gains. The build is cached per
process by its build hash (h, horizon, precision, templates; not the gains): a worker
derives, emits and compiles once per h (fogen.toolchain.cbuild also caches the library
on disk by content), so a sweep or a tuning run over gains needs no rebuild, and a
worker on another machine builds its own C from the spec text on first use.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Sequence

from fogen import __version__
from fogen.codegen.pipeline import Build
from fogen.core.errors import FogenError
from fogen.frontend.spec import PlantSpec, parse_spec, read_text_file
from fogen.simulation import metrics as M
from fogen.simulation.simulate import RUN_STATUSES
from fogen.sweep.cases import Case
from fogen.sweep.config import METRICS, MODES, Chatter
from fogen.sweep.quantities import QuantityError, apply_values

STATUSES = RUN_STATUSES + ("error",)  # a run's outcome (fogen.simulation.simulate), or: it could not start
_CACHE_SIZE = 16                   # controller builds kept per process


@dataclass(frozen=True)
class Row:
    """The outcome of one case. metrics: name -> float (NaN: not measured / did not happen).
    status: ok | diverged (the simulator stopped the run) | step_error (the controller's step
    refused samples, ERR_*: u held there; measured to t_end) | error (the run could not start);
    message says why for all but ok."""

    case_hash: str
    values: tuple[tuple[str, float], ...]
    metrics: tuple[tuple[str, float], ...]
    status: str
    message: str = ""
    seconds: float = 0.0           # wall time of the run on its worker (not part of the result)

    @property
    def diverged_at(self) -> float:
        return dict(self.metrics).get("diverged_at", math.nan)

    def metric(self, name: str) -> float:
        return dict(self.metrics)[name]

    def record(self) -> dict:
        """A flat dict: case_hash, status, message, seconds, the values, the metrics."""
        return {"case_hash": self.case_hash, "status": self.status, "message": self.message,
                "seconds": self.seconds, **dict(self.values), **dict(self.metrics)}


class Evaluator:
    """Runs cases of one spec through the current pipeline (see the module docstring)."""

    kind = "fogen.simulate/emitted-C/runtime-gains"

    def __init__(self, spec_path: str | os.PathLike[str], *, t_end: float | None = None,
                 metrics: Sequence[str] = METRICS, chatter: Chatter = Chatter(), source: str | None = None,
                 mode: str = "sampled", text: str | None = None):
        """spec_path: the spec file, always a path (whatever its characters: a name with a newline
        is a name, never YAML). `text`: the spec's YAML text instead of reading spec_path (which
        then only names it in messages); from_text is the spelling for that."""
        if mode not in MODES:
            raise ValueError(f"unknown simulation mode {mode!r} (one of {', '.join(MODES)})")
        if not isinstance(spec_path, (str, os.PathLike)):
            raise TypeError(f"Evaluator: spec_path must be a path, got {type(spec_path).__name__}")
        if text is not None and not isinstance(text, str):
            raise TypeError(f"Evaluator: text must be str, got {type(text).__name__}")
        self.mode = mode
        path = os.fspath(spec_path)
        self.spec_text = read_text_file(path, "spec") if text is None else text
        self.source = source or path
        self.t_end = None if t_end is None else float(t_end)
        unknown = [m for m in metrics if m not in METRICS]
        if unknown:
            raise ValueError(f"unknown metrics {unknown}")
        self.metrics = tuple(metrics) + (() if "diverged_at" in metrics else ("diverged_at",))
        self.chatter = chatter
        parsed = self.spec()                 # validate now, on the client, not on every worker
        if parsed.simulation is None:
            raise FogenError(f"{self.source}: no `simulation` section: a sweep needs theta, x0, t_end and h")
        self.spec_hash = parsed.spec_hash
        self.horizon = self.t_end if self.t_end is not None else float(parsed.simulation.t_end)
        self.estimate_names = _estimate_names(parsed)

    @classmethod
    def from_text(cls, text: str, *, source: str = "<string>", **settings) -> Evaluator:
        """An Evaluator of spec YAML text (not read from a file); source names it in messages."""
        return cls(source, text=text, **settings)

    # -- pickling: the text and settings only --

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    # -- the interface --

    def spec(self) -> PlantSpec:
        """The parsed spec (parsed once per process)."""
        return _parsed(self.spec_text, self.source)

    def context(self) -> dict:
        return {"evaluator": self.kind, "fogen": __version__, "spec_hash": self.spec_hash,
                "t_end": self.horizon, "mode": self.mode, "metrics": list(self.metrics),
                "chatter": [self.chatter.threshold, self.chatter.window, self.chatter.after]}

    def metric_columns(self) -> list[str]:
        out = []
        for m in self.metrics:
            out.extend(f"sup_est.{name}" for name in self.estimate_names) if m == "sup_est" else out.append(m)
        return out

    def case_spec(self, case: Case) -> PlantSpec:
        return apply_values(self.spec(), case.values, self.t_end)

    def design_key(self, case: Case) -> str:
        """Runs with equal keys use the same controller build: the same h (the gains are set at
        run time)."""
        h = case.values.get("h")
        return hashlib.sha256(repr(h).encode()).hexdigest()[:16]

    def build_spec(self, case: Case) -> PlantSpec:
        """The spec of the case's controller build: the sweep's spec at the case's h (and t_end),
        with runtime gains; its defaults are the spec's gains, whatever the case sets."""
        values = {"h": case.values["h"]} if "h" in case.values else {}
        spec = apply_values(self.spec(), values, self.t_end)
        return dataclasses.replace(spec, design=dataclasses.replace(spec.design, runtime_gains=True))

    def run(self, case: Case) -> Row:
        from fogen.design.model import build_model, with_runtime_gains
        from fogen.simulation.simulate import simulate

        t0 = time.perf_counter()

        def error(message: str) -> Row:
            nan = tuple((m, math.nan) for m in self.metric_columns())
            return Row(case.hash, case.items, nan, "error", message, time.perf_counter() - t0)

        try:
            # the case on the spec, through the spec's reader (eps_inf of the auto rule at its gains)
            model = build_model(self.case_spec(case))
        except (FogenError, QuantityError) as exc:
            return error(str(exc))
        build = _controller((self.spec_hash, self.t_end, self.design_key(case)), lambda: self.build_spec(case))
        gains = with_runtime_gains(model).gains
        if [g.name for g in gains] != [g.name for g in build.model.gains]:
            return error("internal: the case's gains do not fit the build's layout "
                         f"({[g.name for g in gains]} vs {[g.name for g in build.model.gains]})")
        try:
            result = simulate(build, t_end=self.horizon, progress=False, plant=model.simulation,
                              mode=self.mode, gains=[float(g.default) for g in gains])
        except FogenError as exc:
            return error(str(exc))
        values = run_metrics(result, self.horizon, self.metrics, self.chatter)
        metrics = tuple((m, values[m]) for m in self.metric_columns())
        return Row(case.hash, case.items, metrics, result.outcome, result.stopped or result.step_error_text(),
                   time.perf_counter() - t0)


def run_metrics(result, t_end: float, names: Sequence[str], chatter: Chatter) -> dict[str, float]:
    """The requested metrics of one SimulationResult (see fogen/sweep/config.py for their
    definitions). A run that stopped early has no last quarter: those metrics are NaN."""
    t = result.t
    u = result.column("u")
    out: dict[str, float] = {}
    diverged = result.stopped is not None
    lq = M.last_quarter(t)
    for name in names:
        if name == "z1_last_quarter":
            out[name] = math.nan if diverged else M.max_abs(result.column("z1"), lq)
        elif name == "tv_u_rate":
            out[name] = math.nan if diverged else M.total_variation_rate(t[lq], u[lq])
        elif name == "sup_u":
            out[name] = M.max_abs(u)
        elif name == "sup_est":
            for est in result.est_names:
                out[f"sup_est.{est}"] = M.max_abs(result.column(est))
        elif name == "diverged_at":
            out[name] = float(t[-1]) if diverged else math.nan
        elif name == "chatter_onset":
            rate = M.rolling_variation_rate(t, u, chatter.window)
            out[name] = M.first_crossing(t, rate, chatter.threshold, chatter.after)
    return {k: float(v) for k, v in out.items()}


def run_cases(evaluator: Evaluator, cases: Sequence[Case]) -> list[Row]:
    """The task every executor runs: a chunk of cases on one worker."""
    return [evaluator.run(case) for case in cases]


# --- per-process caches -----------------------------------------------------------------

_LOCK = threading.Lock()
_SPECS: dict[str, PlantSpec] = {}
_BUILDS: OrderedDict[tuple, Build] = OrderedDict()


def _parsed(text: str, source: str) -> PlantSpec:
    key = hashlib.sha256(text.encode("utf-8")).hexdigest()
    with _LOCK:
        spec = _SPECS.get(key)
        if spec is None:
            spec = _SPECS[key] = parse_spec(text, source=source)
    return spec


def _controller(key: tuple, build_spec) -> Build:
    """The Build of a case's controller (fogen.codegen.pipeline), its files once per process (with runtime
    gains: once per h). key: what the build depends on, (spec hash, t_end, design_key) (the
    build spec follows from them); build_spec() gives the spec, called only on a miss, so a
    hit costs no spec validation, model or build hash (a few ms per case); a miss reads the
    emitted-code cache before it derives."""
    with _LOCK:
        hit = _BUILDS.get(key)
        if hit is not None:
            _BUILDS.move_to_end(key)
            return hit
    spec = build_spec()                  # outside the lock: it parses the spec under it (_parsed)
    with _LOCK:
        hit = _BUILDS.get(key)
        if hit is not None:
            return hit
        build = Build(spec)
        build.emitted                    # the files: the emitted-code cache's, or emitted now
        _BUILDS[key] = build
        while len(_BUILDS) > _CACHE_SIZE:
            _BUILDS.popitem(last=False)
    return build


def build_count() -> int:
    """How many controller builds this process holds (for tests and benchmarks)."""
    return len(_BUILDS)


def _estimate_names(spec: PlantSpec) -> list[str]:
    from fogen.design.model import build_model

    return [s.name for s in build_model(spec).estimates]

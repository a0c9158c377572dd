"""fogen's Python API (stable names, re-exported by `fogen`).

    spec = fogen.load_spec("plant.yaml")            # or a dict with the same keys, or
                                                    # fogen.example_path("paper_second_order")
    b = fogen.build(spec, out="generated/plant")    # derive + emit (+ write)
    ctrl = b.controller()                           # the emitted C, compiled and bound
    u = ctrl.step(t, x, r, dr)                      # one sample of <name>_step
    res = fogen.simulate(spec, t_end=20)            # closed loop through the emitted C
    report = fogen.verify(spec)                     # fogen verify's checks; report.passed
    fmus = fogen.export_fmu(spec, "out/fmu", plant=True)   # FMI co-simulation FMUs (docs/fmu.md)
    res.t, res.x, res.u, res.z, res.estimates["D"]; res.to_pandas(); res.plot()

Errors in the input (spec, options) raise fogen.FogenError (SpecError for the
spec, with file, key and line). A controller sample that the C step refuses
raises ControllerStepError (status name, the held u); see Controller.step.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from fogen.codegen.controller import (  # noqa: F401  (re-exported: fogen.Controller, ...)
    Controller, ControllerStepError, estimate_groups, scalar_groups)
from fogen.codegen.pipeline import Build, BuildOptions  # noqa: F401  (re-exported: fogen.Build)
from fogen.core.errors import FogenError, echo
from fogen.core.examples import example_path  # noqa: F401  (re-exported: fogen.example_path)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from fogen.checks.results import VerifyReport
    from fogen.fmu.export import ExportedFmu
    from fogen.frontend.spec import PlantSpec
    from fogen.simulation.simulate import SimulationResult

    SpecLike = PlantSpec | str | os.PathLike[str] | Mapping[str, Any]


# -- spec ------------------------------------------------------------------------------

def load_spec(source: SpecLike) -> PlantSpec:
    """A validated PlantSpec from a YAML file path, or from a dict with the file's keys
    (dumped to YAML text and read by the same reader, so it gets the same checks and
    messages). A PlantSpec is returned as it is."""
    from fogen.frontend.spec import PlantSpec, load_spec as read_file, parse_spec

    if isinstance(source, PlantSpec):
        return source
    if isinstance(source, Mapping):
        import yaml

        text = yaml.safe_dump(_plain(source, "", ()), sort_keys=False, allow_unicode=True)
        return parse_spec(text, source="<dict>")
    if isinstance(source, (str, os.PathLike)):
        return read_file(source)
    raise TypeError(f"load_spec: expected a path, a dict or a PlantSpec, got {type(source).__name__}")


def _plain(value: Any, path: str, inside: tuple[int, ...]) -> Any:
    """YAML-safe values: numpy scalars and arrays as Python ones, exact numbers as text.
    Anything else (a complex, an object, a dict holding itself) is a SpecError naming its key."""
    from fractions import Fraction

    import sympy as sp

    from fogen.core.errors import SpecError

    def at(key) -> str:
        return f"{path}.{key}" if path and not isinstance(key, int) else f"{path}[{key}]" if path else str(key)

    if isinstance(value, (Mapping, list, tuple, np.ndarray)):
        if id(value) in inside:
            raise SpecError("<dict>", path, "the value contains itself (a cycle): a spec is a tree of plain values")
        inside = (*inside, id(value))
    if isinstance(value, Mapping):
        return {str(k): _plain(v, at(k), inside) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), path, inside)
    if isinstance(value, (list, tuple)):
        return [_plain(v, at(k), inside) for k, v in enumerate(value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, (Fraction, sp.Rational)):
        return str(value)                    # "1/100": read exactly, as in a YAML string
    if isinstance(value, sp.Basic) and not value.has(sp.I):
        return str(value)
    raise SpecError("<dict>", path, f"a value of type {type(value).__name__} ({echo(repr(value), 40)}) is not a spec "
                                    "value: use numbers, strings, lists and dicts")


# -- build -----------------------------------------------------------------------------

def _with_runtime_gains(spec: PlantSpec, runtime_gains: bool) -> PlantSpec:
    if runtime_gains and not spec.design.runtime_gains:
        import dataclasses

        return dataclasses.replace(spec, design=dataclasses.replace(spec.design, runtime_gains=True))
    return spec


def build(spec: SpecLike, out: str | os.PathLike[str] | None = None, precision: str | None = None,
          history: str | None = None, runtime_gains: bool = False, *, options: BuildOptions | None = None,
          force: bool = False) -> Build:
    """The controller of `spec` through the pipeline (fogen.codegen.pipeline.Build: model,
    derivation, code, library, each once, on first use), its C emitted (precision: double |
    float, default the spec's; or `options`, a BuildOptions); with `out`, the files written
    there (only those that changed, all or none; a file fogen did not write is refused unless
    `force`). runtime_gains: the gains as run-time inputs (<name>_set_gains; as
    design.runtime_gains: true). An unchanged spec's files come from the emitted-code cache."""
    spec = _with_runtime_gains(load_spec(spec), runtime_gains)
    if options is None:
        options = BuildOptions(precision=precision, history=history)
    elif precision is not None or history is not None:
        raise FogenError("give the precision and the history in `options` or as arguments, not both")
    result = Build(spec, options)
    result.emitted                       # the files (cached or emitted): errors surface here
    if out is not None:
        result.write(out, force=force)
    return result


def export_fmu(spec: SpecLike, out: str | os.PathLike[str], fmi: int = 2, precision: str | None = None,
               plant: bool = False, dr: str = "exact", runtime_gains: bool = False,
               force: bool = False) -> list[ExportedFmu]:
    """`fogen fmu`: the controller of `spec` as an FMI `fmi` (2 or 3) co-simulation FMU
    out/<name>.fmu, with `plant` also the plant out/<name>_plant.fmu (docs/fmu.md). dr
    "on-target": the FMU computes D^alpha r from the samples of r (no dr input). Checks the
    request before the derivation; writes all files or none. Returns what was written (path,
    interface, token, size)."""
    from fogen.fmu.export import check_request, check_targets, export

    spec = _with_runtime_gains(load_spec(spec), runtime_gains)
    b = Build(spec, BuildOptions(precision=precision))      # its model serves the checks and the export
    check_request(b.model, spec.source, fmi, dr, plant)
    check_targets(out, spec.name, plant, force)
    return export(b.derivation, b.code, out, fmi=fmi, dr=dr, plant=plant, force=force)


def verify(spec: SpecLike, points: int = 100, seed: int = 1, precision: str | None = None,
           runtime_gains: bool = False) -> VerifyReport:
    """`fogen verify`: the checks of the spec's build (docs/method.md#sampled-data-check,
    #closed-loop-run; the README's Verification section) at `points` random points (seed).
    report.passed (a WARN passes), report.warned (what `--strict` fails on), and per check
    .verdict (ok | warn | fail | skip), .line() as the CLI prints it, .summary() as --json."""
    from fogen.checks.verify import verify as run_checks

    b = build(spec, precision=precision, runtime_gains=runtime_gains)
    return run_checks(b.derivation, b.code, points=points, seed=seed, build=b)


# -- simulation --------------------------------------------------------------------------

@dataclass
class Result:
    """A closed-loop run through the emitted C: one row per integrator node."""

    raw: SimulationResult
    build: Build

    @property
    def name(self) -> str:
        return self.raw.name

    @property
    def columns(self) -> list[str]:
        return list(self.raw.columns)

    @property
    def data(self) -> np.ndarray:
        return self.raw.data

    def column(self, name: str) -> np.ndarray:
        return self.raw.column(name)

    def _block(self, prefix: str, count: int) -> np.ndarray:
        return np.column_stack([self.column(f"{prefix}{i}") for i in range(1, count + 1)]) if count else \
            np.zeros((len(self.t), 0))

    @property
    def t(self) -> np.ndarray:
        return self.column("t")

    @property
    def x(self) -> np.ndarray:
        """states, shape (nodes, n)"""
        return self._block("x", self.raw.n)

    @property
    def u(self) -> np.ndarray:
        return self.column("u")

    @property
    def r(self) -> np.ndarray:
        return self.column("r")

    @property
    def dr(self) -> np.ndarray:
        return self.column("dr")

    @property
    def d(self) -> np.ndarray:
        return self.column("d")

    @property
    def z(self) -> np.ndarray:
        """virtual errors z_1..z_n, shape (nodes, n)"""
        return self._block("z", self.raw.n)

    @property
    def alpha(self) -> np.ndarray:
        """virtual controls alpha_1..alpha_{n-1}, shape (nodes, n - 1)"""
        return self._block("alpha", self.raw.n - 1)

    @property
    def est(self) -> np.ndarray:
        """every estimate in the manifest's layout, shape (nodes, NEST)"""
        return np.column_stack([self.column(name) for name in self.raw.est_names])

    @property
    def estimates(self) -> dict[str, np.ndarray]:
        """theta_v1, ..., rho: arrays of shape (nodes, size of the group); D: shape (nodes,).
        The shapes of Controller.estimates with a leading axis of nodes."""
        est = self.est
        scalars = scalar_groups(self.build.manifest)
        return {key: est[:, idx[0]] if key in scalars else est[:, idx]
                for key, idx in estimate_groups(self.build.manifest).items()}

    @property
    def stopped(self) -> str | None:
        return self.raw.stopped

    @property
    def status(self) -> str:
        """ok, diverged (stopped early) or step_error (the controller's step refused samples with an
        ERR_* status and held u there: `step_errors`, name -> (samples, first t)); as the CLI's."""
        return self.raw.outcome

    @property
    def step_errors(self) -> dict[str, tuple[int, float]]:
        return dict(self.raw.step_errors)

    @property
    def notes(self) -> list[str]:
        return list(self.raw.notes)

    @property
    def warnings(self) -> list:
        """What the run should tell its reader (RunWarning: kind, message, value, threshold, first_t):
        chattering, estimate_bound, diverged, out_of_region, saturated (as the CLI's)."""
        return list(self.raw.warnings)

    @property
    def noise(self) -> np.ndarray | None:
        """The measurement noise each sample's step saw added to x (samples x n), None without noise."""
        return self.raw.noise

    def summary(self) -> str:
        return self.raw.summary()

    def __repr__(self) -> str:
        t = self.t
        end = f"stopped at t = {t[-1]:.6g}" if self.stopped else self.status
        return (f"<fogen.Result {self.name}: {self.raw.mode}, {len(t)} rows, t = {t[0]:g}..{t[-1]:.6g}, "
                f"{len(self.columns)} columns, {end}>")

    def save(self, path: str | os.PathLike[str]) -> Path:
        """The run's table and its sidecar, as `fogen simulate` writes them, in the format of the
        path's suffix: .csv, .npz or .parquet (fogen.simulation.outputs). Returns the path."""
        from fogen.simulation.outputs import LOG_FORMATS, write_log

        path = Path(path)
        fmt = path.suffix.lstrip(".")
        if fmt not in LOG_FORMATS:
            raise ValueError(f"Result.save: the suffix of {path.name!r} names no format (.csv, .npz or .parquet)")
        return write_log(self.raw, path, fmt)

    def to_pandas(self):
        """The run as a pandas DataFrame (the CSV's columns; needs pandas: the `pandas` extra)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Result.to_pandas needs pandas: pip install 'fogen[pandas]'") from None
        return pd.DataFrame(self.data, columns=self.columns)

    def plot(self) -> dict[str, Figure]:
        """matplotlib Figures (states, errors, control, estimates); no pyplot state is touched."""
        from fogen.simulation.figures import figures

        return figures(self.raw)


def simulate(spec: SpecLike, t_end: float | None = None, *, h: float | None = None, robust: str | None = None,
             uncontrolled: bool = False, precision: str | None = None, progress: bool = False,
             mode: str = "sampled", substeps: int | None = None, log: str = "samples", noise=None,
             noise_seed: int | None = None, **options: Any) -> Result:
    """The spec's closed loop (its `simulation` section) through the emitted C, as
    `fogen simulate` runs it: t_end, h and robust override the spec (validated as YAML
    values are), the controller is built for that simulation. mode "sampled" (default,
    as the CLI): the shipped step with u held and the plant on h/substeps; "joint": plant
    and controller integrated together. log (sampled mode, as the CLI's --log): "samples"
    (default) keeps the rows at t = k h, "nodes" every plant node. noise (as the CLI's --noise):
    simulation.noise.std, a number for every state or one per state, or a dict of the keys of
    simulation.noise (std, seed, quantum); noise_seed: simulation.noise.seed; validated as YAML
    values are, and the design rules that read the noise see them (docs/method.md#measurement-noise).
    Extra keyword options go to fogen.simulation.simulate.simulate."""
    from fogen.frontend.spec import simulation_overrides
    from fogen.simulation.simulate import simulate as run

    if log not in ("samples", "nodes"):
        raise FogenError(f"unknown log {log!r} (samples or nodes)")
    noise = noise.tolist() if hasattr(noise, "tolist") else noise        # a numpy array or scalar
    spec = simulation_overrides(load_spec(spec), t_end=t_end, h=h, robust=robust, noise=noise, noise_seed=noise_seed)
    b = build(spec, precision=precision)
    raw = run(b, uncontrolled=uncontrolled, progress=progress, mode=mode, substeps=substeps,
              samples_only=mode == "sampled" and log == "samples", **options)
    return Result(raw=raw, build=b)

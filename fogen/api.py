"""fogen's Python API (stable names, re-exported by `fogen`).

    spec = fogen.load_spec("plant.yaml")            # or a dict with the same keys, or
                                                    # fogen.example_path("paper_second_order")
    b = fogen.build(spec, out="generated/plant")    # derive + emit (+ write)
    ctrl = b.controller()                           # the emitted C, compiled and bound
    u = ctrl.step(t, x, r, dr)                      # one sample of <name>_step
    res = fogen.simulate(spec, t_end=20)            # closed loop through the emitted C
    fmus = fogen.export_fmu(spec, "out/fmu", plant=True)   # FMI co-simulation FMUs (docs/fmu.md)
    res.t, res.x, res.u, res.z, res.estimates["D"]; res.to_pandas(); res.plot()

Errors in the input (spec, options) raise fogen.FogenError (SpecError for the
spec, with file, key and line). A controller sample that the C step refuses
raises ControllerStepError (status name, the held u); see Controller.step.
"""

from __future__ import annotations

import ctypes
import os
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from fogen.core.errors import FogenError, echo
from fogen.core.examples import example_path  # noqa: F401  (re-exported: fogen.example_path)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from fogen.codegen.binding import Library
    from fogen.codegen.emit import EmittedCode
    from fogen.codegen.manifest import Manifest
    from fogen.design.derive import Controller as Derivation
    from fogen.fmu.export import ExportedFmu
    from fogen.frontend.spec import PlantSpec
    from fogen.simulation.simulate import SimulationResult

    SpecLike = PlantSpec | str | os.PathLike[str] | Mapping[str, Any]


#: manifest function names that read the controller's estimates (C accessor), first match wins
ESTIMATE_ACCESSORS = ("estimates", "get_estimates", "read_estimates", "ctrl_estimates")


class ControllerStepError(RuntimeError):
    """The C step refused a sample (an ERR_* status; fogen.codegen.signatures.refused): u is the
    held last u, the estimates are unchanged."""

    def __init__(self, name: str, status: str, code: int, t: float, u: float):
        self.status, self.code, self.t, self.u = status, code, t, u
        super().__init__(f"{name}_step at t = {t:.6g}: {status} ({code}); u held at {u:.6g}")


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

@dataclass
class Build:
    """One derived and emitted controller."""

    spec: PlantSpec
    derivation: Derivation                   # fogen.design.derive.Controller: the derived design
    code: EmittedCode
    out_dir: Path | None = None
    written: list[Path] = field(default_factory=list)

    @property
    def manifest(self) -> Manifest:
        return self.code.manifest

    @property
    def name(self) -> str:
        return self.code.name

    def controller(self, est0=None, raise_on_error: bool = True) -> Controller:
        """The emitted `<name>_step` compiled for this host and bound from the manifest."""
        return Controller(self, est0=est0, raise_on_error=raise_on_error)

    def __repr__(self) -> str:
        where = f"{len(self.written)} files written to {self.out_dir}" if self.written else \
            f"up to date in {self.out_dir}" if self.out_dir is not None else "not written"
        return (f"<fogen.Build {self.name}: n = {self.spec.n}, {self.code.precision}, build "
                f"{self.code.build_hash[:12]}, {len(self.code.files)} files, {where}>")


def _with_runtime_gains(spec: PlantSpec, runtime_gains: bool) -> PlantSpec:
    if runtime_gains and not spec.design.runtime_gains:
        import dataclasses

        return dataclasses.replace(spec, design=dataclasses.replace(spec.design, runtime_gains=True))
    return spec


def build(spec: SpecLike, out: str | os.PathLike[str] | None = None, precision: str | None = None,
          history: str | None = None, runtime_gains: bool = False) -> Build:
    """Derive the controller of `spec` and emit its C (precision: double | float, default the
    spec's); with `out`, write the files there (only those that changed, all or none).
    runtime_gains: the gains as run-time inputs (<name>_set_gains; as design.runtime_gains: true)."""
    from fogen.codegen.emit import emit, write
    from fogen.design.derive import derive
    from fogen.design.model import build_model

    spec = _with_runtime_gains(load_spec(spec), runtime_gains)
    if precision is not None and precision not in ("double", "float"):
        raise FogenError(f"precision must be double or float, not {precision!r}")
    ctrl = derive(build_model(spec))
    code = emit(ctrl, precision or spec.precision, history)
    result = Build(spec=spec, derivation=ctrl, code=code)
    if out is not None:
        result.out_dir = Path(out)
        result.written = write(code, result.out_dir)
    return result


def export_fmu(spec: SpecLike, out: str | os.PathLike[str], fmi: int = 2, precision: str | None = None,
               plant: bool = False, dr: str = "exact", runtime_gains: bool = False,
               force: bool = False) -> list[ExportedFmu]:
    """`fogen fmu`: the controller of `spec` as an FMI `fmi` (2 or 3) co-simulation FMU
    out/<name>.fmu, with `plant` also the plant out/<name>_plant.fmu (docs/fmu.md). dr
    "on-target": the FMU computes D^alpha r from the samples of r (no dr input). Checks the
    request before the derivation; writes all files or none. Returns what was written (path,
    interface, token, size)."""
    from fogen.design.model import build_model
    from fogen.fmu.export import check_request, check_targets, export

    spec = _with_runtime_gains(load_spec(spec), runtime_gains)
    check_request(build_model(spec), spec.source, fmi, dr, plant)
    check_targets(out, spec.name, plant, force)
    b = build(spec, precision=precision)
    return export(b.derivation, b.code, out, fmi=fmi, dr=dr, plant=plant, force=force)


# -- the emitted controller --------------------------------------------------------------

def _library(code: EmittedCode) -> Library:
    from fogen.codegen.binding import bind
    from fogen.toolchain.cbuild import compile_shared, load

    return bind(load(compile_shared(code.files, code.manifest.files["source"])), code.manifest)


def _scalar_groups(manifest: Manifest) -> set[str]:
    """The groups that are one estimate by nature (D: its slot name is not indexed)."""
    names = {slot.name for slot in manifest.estimates}
    return {key for key, idx in _estimate_groups(manifest).items() if len(idx) == 1 and key in names}


def _estimate_groups(manifest: Manifest) -> dict[str, list[int]]:
    """theta_v1_1, theta_v1_2 -> theta_v1; rho1, rho2 -> rho; D -> D (indices in layout order)."""
    groups: dict[str, list[int]] = {}
    for slot in sorted(manifest.estimates, key=lambda s: s.index):
        if re.search(r"_\d+$", slot.name):
            key = re.sub(r"_\d+$", "", slot.name)
        elif re.fullmatch(r"[A-Za-z]+\d+", slot.name):
            key = re.sub(r"\d+$", "", slot.name)
        else:
            key = slot.name
        groups.setdefault(key, []).append(slot.index)
    return groups


class Controller:
    """The emitted controller object `<name>_ctrl` with `<name>_init` / `<name>_step`.

    step(t, x, r, dr) -> u takes one sample (t: time since init, x: the measured
    state, n values, r and dr = D^alpha r at t) and returns the control to hold until
    the next sample. `status` is the name of the last status code ("OK",
    "BEYOND_HORIZON": taken; "ERR_INPUT", "ERR_GAIN", "ERR_NONFINITE": refused; see the
    manifest). A refused sample raises ControllerStepError (with raise_on_error=False
    it returns the held u instead and only sets `status`). Sizes, signatures and codes
    come from the manifest; an array of another length or shape is a ValueError.

    Threads: every call holds the instance's lock, so threads sharing one Controller
    take turns (each call sees its own x and gets its own u; `status` is the last
    call's, of whichever thread). The C itself is re-entrant per instance, not
    shareable: one <name>_ctrl per thread runs in parallel, one shared needs a lock."""

    def __init__(self, build: Build, est0=None, raise_on_error: bool = True):
        from fogen.codegen.signatures import refused

        manifest = build.manifest
        if manifest is None or not manifest.has("step"):
            raise FogenError(f"{build.name}: no controller step was emitted (the spec gives no sampling "
                             "period: set integrator.h or simulation.h)")
        self.build = build
        self.manifest = manifest
        self.name = manifest.name
        self.h = float(manifest.h)
        self.raise_on_error = raise_on_error
        self._lib = _library(build.code)
        self._struct = self._lib.struct("ctrl")
        self._codes = {v: k for k, v in manifest.status.items()}
        self._taken = {v for k, v in manifest.status.items() if not refused(k)}    # OK, BEYOND_HORIZON
        self._x = np.zeros(manifest.sizes["NX"], dtype=self._lib.dtype)
        self._u = np.zeros(1, dtype=self._lib.dtype)
        self._accessor = next((a for a in ESTIMATE_ACCESSORS if manifest.has(a)), None)
        self._groups = _estimate_groups(manifest)
        self._lock = threading.RLock()         # one call at a time on the struct and the buffers
        self._scalars = _scalar_groups(manifest)
        self.status = "OK"
        self.reset(est0)

    def __repr__(self) -> str:
        gains = f", {len(self.gain_names)} runtime gains" if self.manifest.gains else ""
        return (f"<fogen.Controller {self.name}: n = {self.n}, {self.n_est} estimates, h = {self.h:g}, "
                f"{self.manifest.precision}{gains}, status {self.status}>")

    @property
    def n(self) -> int:
        return self.manifest.sizes["NX"]

    @property
    def n_est(self) -> int:
        return self.manifest.sizes["NEST"]

    def default_est0(self) -> np.ndarray:
        """The spec's initial estimates (simulation section), else zeros."""
        sim = self.build.derivation.model.simulation
        if sim is not None:
            return np.array([float(v) for v in sim.est0])
        return np.zeros(self.n_est)

    def reset(self, est0=None) -> None:
        """`<name>_init` again: estimates est0 (NEST values in the manifest's layout;
        default default_est0()), the history emptied, the next sample is sample 0. In a
        runtime-gain build init loads the default gains: set_gains again after a reset."""
        values = self.default_est0() if est0 is None else self._vector(est0, self.n_est, "est0", "NEST")
        with self._lock:
            code = int(self._lib.init(self._struct, self.h, self._lib.as_array(values)))
            self.status = self._codes.get(code, str(code))
        if code != 0:
            raise FogenError(f"{self.name}_init failed: {self.status} ({code})")

    @property
    def gain_names(self) -> list[str]:
        """The runtime gains' names in the layout <NAME>_GAIN_* (empty: constant gains)."""
        return [g.name for g in sorted(self.manifest.gains, key=lambda g: g.index)]

    def default_gains(self) -> dict[str, float]:
        """name -> default value (<name>_gains_default); a runtime-gain build only."""
        self._need_gains()
        g = np.zeros(self.manifest.sizes["NGAINS"], dtype=self._lib.dtype)
        with self._lock:
            self._lib.gains_default(g)
        return {name: float(v) for name, v in zip(self.gain_names, g)}

    @property
    def gains(self) -> dict[str, float]:
        """name -> the value in use (<name>_get_gains)."""
        self._need_gains()
        g = np.zeros(self.manifest.sizes["NGAINS"], dtype=self._lib.dtype)
        with self._lock:
            self._lib.get_gains(self._struct, g)
        return {name: float(v) for name, v in zip(self.gain_names, g)}

    def set_gains(self, gains) -> None:
        """<name>_set_gains: a mapping name -> value (the others keep their value in use) or the
        whole vector in the layout <NAME>_GAIN_*. Raises FogenError when the C refuses them
        (ERR_GAINS: not finite, not > 0, or a Gamma_i not symmetric positive definite); the
        gains in use are then unchanged. A Gamma_i entry given by name sets its mirror too."""
        self._need_gains()
        with self._lock:                         # the gains in use read and replaced in one go
            if isinstance(gains, Mapping):
                in_use = self.gains
                vector = self.manifest.gain_vector(dict(gains), base=[in_use[n] for n in self.gain_names])
            else:
                vector = self._vector(gains, len(self.gain_names), "the gain vector", "NGAINS")
            code = int(self._lib.set_gains(self._struct, self._lib.as_array(vector)))
        if code != 0:
            raise FogenError(f"{self.name}_set_gains refused the gains: {self._codes.get(code, code)} "
                             "(a gain not finite or not > 0, or a Gamma_i not symmetric positive definite); "
                             "the gains in use are unchanged")

    def _need_gains(self) -> None:
        if not self.manifest.gains:
            raise FogenError(f"{self.name}: this build has constant gains (build with runtime_gains=True)")

    def _vector(self, values, size: int, what: str, macro: str) -> np.ndarray:
        """values as exactly `size` floats: a 1-D sequence of that length (a scalar when size is 1).
        Anything else is a ValueError naming the size (numpy would broadcast a scalar or a
        1-element list over every entry)."""
        try:
            array = np.asarray(values, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{self.name}: {what} must be {size} real numbers ({macro} = {size}): {exc}") from None
        if array.ndim == 0 and size == 1:
            array = array.reshape(1)
        if array.shape != (size,):
            raise ValueError(f"{self.name}: {what} must be a 1-D sequence of {macro} = {size} values, "
                             f"got shape {array.shape}")
        return array

    def step(self, t: float, x, r: float = 0.0, dr: float = 0.0) -> float:
        """One sample of `<name>_step`; returns u. x: the n = NX state values (1-D)."""
        values = self._vector(x, self.n, "x", "n")
        with self._lock:
            self._x[:] = values
            code = int(self._lib.step(self._struct, float(t), self._x, float(r), float(dr), self._u))
            self.status = status = self._codes.get(code, str(code))
            u = float(self._u[0])
        if self.raise_on_error and code not in self._taken:
            raise ControllerStepError(self.name, status, code, float(t), u)
        return u

    def save(self) -> bytes:
        """A snapshot of the whole controller (the raw `<name>_ctrl` memory: integrator
        history, estimates, last u); restore() returns to it. Valid for this build on this
        machine only. With save/restore the controller is a pure function of (state, input),
        as a discrete-time system library expects (see tests/test_python_control.py)."""
        with self._lock:
            return bytes(self._struct)

    def restore(self, snapshot: bytes) -> None:
        """Continue from a save() of this build."""
        if len(snapshot) != len(self._struct):
            raise ValueError(f"{self.name}: a snapshot has {len(self._struct)} bytes, got {len(snapshot)}")
        with self._lock:
            ctypes.memmove(self._struct, snapshot, len(self._struct))

    @property
    def estimates(self) -> dict[str, np.ndarray | float]:
        """The estimates at the last accepted sample, by group of the manifest's layout:
        theta_v1, theta_v2, ... (q_i values each), rho (n - 1 values), D (a float). The same
        shapes as Result.estimates without its leading axis of nodes."""
        flat = self.estimate_vector()
        return {key: float(flat[idx[0]]) if key in self._scalars else flat[idx].copy()
                for key, idx in self._groups.items()}

    def estimate_vector(self) -> np.ndarray:
        """All NEST estimates in the manifest's layout (through the C accessor)."""
        if self._accessor is None:
            # TODO(lead): the C rewrite adds an accessor of the controller's estimates; once
            # signatures.py declares it, add its name to ESTIMATE_ACCESSORS if it is not there.
            raise NotImplementedError(
                f"{self.name}: this build has no C accessor for the controller's estimates "
                f"(none of {', '.join(ESTIMATE_ACCESSORS)} in the manifest); the emitted C of this "
                "fogen version keeps them private to <name>_ctrl")
        out = np.zeros(self.n_est, dtype=self._lib.dtype)
        with self._lock:
            getattr(self._lib, self._accessor)(self._struct, out)
        return out.astype(float)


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
        scalars = _scalar_groups(self.build.manifest)
        return {key: est[:, idx[0]] if key in scalars else est[:, idx]
                for key, idx in _estimate_groups(self.build.manifest).items()}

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
    raw = run(b.derivation, b.code, uncontrolled=uncontrolled, progress=progress, mode=mode, substeps=substeps,
              samples_only=mode == "sampled" and log == "samples", **options)
    return Result(raw=raw, build=b)

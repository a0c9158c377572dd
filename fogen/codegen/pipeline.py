"""The one pipeline every front door shares: spec -> model -> derivation -> emitted code -> library.

    b = Build(spec, BuildOptions(precision="float"))     # nothing computed yet
    b.model            # fogen.design.model.build_model(spec)                 (once)
    b.build_hash       # of the model and the options: known before the derivation
    b.derivation       # fogen.design.derive.derive(model)                   (once)
    b.code             # fogen.codegen.emit.emit(derivation, ...)            (once; with the CasADi functions)
    b.emitted          # the emitted files and manifest: b.code's, or the emitted-code cache's
                       # entry of this build hash (then nothing is derived or emitted)
    b.library()        # compiled for this host and bound from the manifest  (once)
    b.controller()     # the emitted <name>_step as a Python object (fogen.codegen.controller)
    b.self_check()     # the derivation's partials against CasADi's AD (fogen.codegen.self_check)
    b.write(out_dir)   # the files that changed, all or none; b.differences(out_dir): build --check

Stages run on first use and are kept, so a caller asks for what it needs and nothing runs
twice. `with_options` gives the build of the same spec with other options, sharing the model
and the derivation (the options shape only the emission).

The emitted-code cache ($FOGEN_CACHE/emitted, private like the compile cache) holds the files
of every build this user emitted, under the build hash (fogen.codegen.emit.build_hash: the
resolved model, the options, fogen's version, its templates and the source that shapes the
output) and the versions of the libraries that shape the bytes (CasADi's cse, sympy, jinja2,
numpy, mpmath). A warm `fogen simulate` of an unchanged spec reads the files from there and the
library from the compile cache: it neither derives nor emits (tests/test_pipeline.py). It still
imports sympy (the spec reader) and CasADi (z and alpha over the run, from the cached graphs).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ContextManager

from fogen.codegen.manifest import Manifest
from fogen.core.errors import FogenError

if TYPE_CHECKING:
    from fogen.codegen.binding import Library
    from fogen.codegen.controller import Controller
    from fogen.codegen.emit import EmittedCode
    from fogen.codegen.output import Difference
    from fogen.codegen.self_check import SelfCheck
    from fogen.design.derive import Derivation
    from fogen.design.model import PlantModel
    from fogen.frontend.spec import PlantSpec

#: the libraries whose versions can change the emitted bytes (keyed into the emitted-code cache)
SHAPING_LIBRARIES = ("casadi", "sympy", "jinja2", "numpy", "mpmath")
CACHE_FORMAT = 1
#: the expression graphs a simulation evaluates over a whole run (z, alpha; |g(x)|), kept with the files
RUN_GRAPHS = ("errors", "input_gain")
PRECISIONS = ("double", "float")

Stage = Callable[[str], ContextManager[Any]]


@dataclass(frozen=True)
class BuildOptions:
    """What the emission takes besides the spec (None: the default)."""

    precision: str | None = None      # double | float; default the spec's
    history: str | None = None        # the integrator history's type; default the precision
    substeps: int | None = None       # plant nodes per sample of the sampled driver; default SUBSTEPS

    def __post_init__(self) -> None:
        if self.precision is not None and self.precision not in PRECISIONS:
            raise FogenError(f"precision must be double or float, not {self.precision!r}")
        if self.history is not None and self.history not in PRECISIONS:
            raise FogenError(f"history precision must be double or float, got {self.history!r}")
        if self.substeps is not None and (isinstance(self.substeps, bool) or int(self.substeps) != self.substeps
                                          or self.substeps < 1):
            raise FogenError(f"substeps must be a positive integer, got {self.substeps}")


@dataclass(frozen=True)
class RunGraph:
    """One expression function as a serialized CasADi graph (what the simulation maps over a
    run's rows); `function` deserializes it once per process (casadi imported then)."""

    name: str
    inputs: tuple[str, ...]          # the input ports' names, in order
    serialized: str                  # casadi.Function.serialize()

    @property
    def function(self):
        return _deserialize(self.serialized)


@functools.lru_cache(maxsize=32)
def _deserialize(text: str):
    import casadi

    return casadi.Function.deserialize(text)


@dataclass(frozen=True)
class EmittedFiles:
    """The emitted files of one build and the manifest they carry: what a simulation, a
    binding or a write needs (fogen.codegen.emit.EmittedCode adds the CasADi functions)."""

    name: str
    precision: str
    build_hash: str
    files: dict[str, str]
    sizes: dict[str, int]
    manifest: Manifest
    graphs: dict[str, RunGraph]


def run_graph(code: EmittedCode | EmittedFiles, name: str) -> RunGraph:
    """The RunGraph `name` of emitted code, cached or fresh: the same serialized graph either
    way, so a run evaluates the same operations whether its build came from the cache or not."""
    graphs = getattr(code, "graphs", None)
    if graphs is None:
        graphs = _graphs_of(code)
    return graphs[name]


def _no_stage(_text: str) -> ContextManager[Any]:
    return contextlib.nullcontext()


class Build:
    """One controller through the pipeline (module docstring). `stage(text)` is a context
    manager the stages run in (the CLI's progress lines); out_dir/written: the last write."""

    def __init__(self, spec: PlantSpec | None, options: BuildOptions | None = None, *, stage: Stage | None = None,
                 model: PlantModel | None = None, derivation: Derivation | None = None):
        if spec is None and model is None and derivation is None:
            raise TypeError("Build needs a spec, a model or a derivation")
        self.spec = spec                 # None: a build of a resolved model (Build.of_model)
        self.options = options or BuildOptions()
        self._stage = stage or _no_stage
        self.out_dir: Path | None = None
        self.written: list[Path] = []
        if model is not None:
            self.__dict__["model"] = model
        if derivation is not None:
            self.__dict__["derivation"] = derivation
            self.__dict__.setdefault("model", derivation.model)

    @classmethod
    def of_model(cls, model: PlantModel, options: BuildOptions | None = None, *,
                 stage: Stage | None = None) -> Build:
        """The build of a resolved model (a caller changed design values: model.constant(), a
        sweep's case), with no spec file behind it."""
        return cls(None, options, stage=stage, model=model)

    # -- the stages ------------------------------------------------------------------------

    @functools.cached_property
    def model(self) -> PlantModel:
        from fogen.design.model import build_model

        return build_model(self.spec)

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def precision(self) -> str:
        return self.options.precision or self.model.precision

    @property
    def history(self) -> str:
        return self.options.history or self.precision

    @property
    def substeps(self) -> int:
        from fogen.frontend.schema import DEFAULT_SUBSTEPS

        return DEFAULT_SUBSTEPS if self.options.substeps is None else int(self.options.substeps)

    @functools.cached_property
    def build_hash(self) -> str:
        from fogen.codegen.emit import build_hash

        return build_hash(self.model, self.precision, self.history, self.substeps)

    @functools.cached_property
    def derivation(self) -> Derivation:
        from fogen.design.derive import derive

        with self._stage(f"deriving the controller for {self.name} (n = {self.model.n})"):
            return derive(self.model)

    @functools.cached_property
    def code(self) -> EmittedCode:
        from fogen.codegen.emit import emit

        with self._stage(f"emitting C ({self.precision})"):
            code = emit(self.derivation, self.precision, self.options.history, substeps=self.options.substeps)
        _store(code)
        return code

    @functools.cached_property
    def emitted(self) -> EmittedFiles:
        if "code" in self.__dict__:
            return _files_of(self.code)
        return _load(self.build_hash, self.name) or _files_of(self.code)

    @property
    def manifest(self) -> Manifest:
        return self.emitted.manifest

    @property
    def files(self) -> dict[str, str]:
        return self.emitted.files

    def library(self) -> Library:
        """The emitted C compiled for this host (compile cache) and bound from the manifest."""
        return self._library

    @functools.cached_property
    def _library(self) -> Library:
        from fogen.codegen.binding import open_library

        return open_library(self.emitted)

    def controller(self, est0=None, raise_on_error: bool = True) -> Controller:
        """The emitted `<name>_step` compiled for this host, as a Python object."""
        from fogen.codegen.controller import Controller

        return Controller(self, est0=est0, raise_on_error=raise_on_error)

    def self_check(self) -> SelfCheck:
        from fogen.codegen.self_check import self_check

        return self_check(self.derivation)

    # -- other builds of the same spec -----------------------------------------------------

    def with_options(self, **changes) -> Build:
        """The build of the same spec with these options changed (model and derivation shared)."""
        options = dataclasses.replace(self.options, **changes)
        if options == self.options:
            return self
        other = Build(self.spec, options, stage=self._stage, model=self.model)
        if "derivation" in self.__dict__:
            other.__dict__["derivation"] = self.derivation
        return other

    def with_model(self, model: PlantModel) -> Build:
        """The build of another resolved model (e.g. a design value overridden by a caller)."""
        return Build(self.spec, self.options, stage=self._stage, model=model)

    # -- the output folder -----------------------------------------------------------------

    def differences(self, out_dir: str | Path) -> list[Difference]:
        """What out_dir lacks or holds differently from this build (empty: up to date). An
        intact folder of this build is judged by its manifest's checksums alone; otherwise the
        files are compared one by one."""
        from fogen.codegen.output import compare, differences

        found = differences(out_dir, self.name, self.build_hash)
        if any(d.file == f"{self.name}.json" and d.reason != "edited" for d in found):
            found = compare(self.emitted, out_dir)
        return found

    def up_to_date(self, out_dir: str | Path) -> bool:
        """out_dir holds exactly the files of this build (by the manifest's checksums)."""
        from fogen.codegen.output import differences

        return not differences(out_dir, self.name, self.build_hash)

    def write(self, out_dir: str | Path, force: bool = False) -> list[Path]:
        """Write the files that changed, all or none (fogen.codegen.output.write)."""
        from fogen.codegen.output import write

        self.out_dir = Path(out_dir)
        self.written = write(self.emitted, self.out_dir, force=force)
        return self.written

    def __repr__(self) -> str:
        where = f"{len(self.written)} files written to {self.out_dir}" if self.written else \
            f"up to date in {self.out_dir}" if self.out_dir is not None else "not written"
        emitted = self.__dict__.get("emitted")
        files = f"{len(emitted.files)} files" if emitted is not None else "not emitted yet"
        return (f"<fogen.Build {self.name}: n = {self.model.n}, {self.precision}, build "
                f"{self.build_hash[:12]}, {files}, {where}>")


# -- the emitted-code cache ------------------------------------------------------------------

def _files_of(code: EmittedCode | EmittedFiles) -> EmittedFiles:
    if isinstance(code, EmittedFiles):
        return code
    return EmittedFiles(code.name, code.precision, code.build_hash, code.files, dict(code.sizes), code.manifest,
                        _graphs_of(code))


_GRAPHS: dict[str, dict[str, RunGraph]] = {}


def _graphs_of(code: EmittedCode) -> dict[str, RunGraph]:
    hit = _GRAPHS.get(code.build_hash)
    if hit is None:
        hit = _GRAPHS[code.build_hash] = {
            f.name: RunGraph(f.name, tuple(p.name for p in f.inputs), f.function.serialize())
            for f in code.functions if f.name in RUN_GRAPHS}
    return hit


def _library_versions() -> dict[str, str]:
    out = {}
    for lib in SHAPING_LIBRARIES:
        try:
            out[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            out[lib] = "absent"
    return out


def _key(build_hash: str, name: str) -> dict[str, Any]:
    return {"format": CACHE_FORMAT, "build_hash": build_hash, "name": name, "libraries": _library_versions()}


def _path(key: dict[str, Any]) -> Path:
    from fogen.fractional.scheme_cache import json_entry_path

    return json_entry_path("emitted", key)


def _load(build_hash: str, name: str) -> EmittedFiles | None:
    """The cached files of this build, or None (missing, foreign, corrupt, or not what the
    manifest's own checksums say)."""
    from fogen.codegen.output import intact
    from fogen.fractional.scheme_cache import load_json

    key = _key(build_hash, name)
    try:
        payload = load_json(_path(key), key)
    except FogenError:               # an unusable cache folder: emit as if nothing were cached
        return None
    try:
        files = {str(k): str(v) for k, v in payload["files"].items()}
        if not intact(files, f"{name}.json"):
            return None
        manifest = Manifest.from_json(files[f"{name}.json"])
        sizes = {str(k): int(v) for k, v in payload["sizes"].items()}
        graphs = {str(g["name"]): RunGraph(str(g["name"]), tuple(str(i) for i in g["inputs"]), str(g["serialized"]))
                  for g in payload["graphs"]}
        return EmittedFiles(name, str(payload["precision"]), build_hash, files, sizes, manifest, graphs)
    except (TypeError, KeyError, ValueError, AttributeError):
        return None


def _store(code: EmittedCode) -> None:
    from fogen.fractional.scheme_cache import store_json

    key = _key(code.build_hash, code.name)
    try:
        store_json(_path(key), key, {"precision": code.precision, "files": code.files, "sizes": dict(code.sizes),
                                     "graphs": [dataclasses.asdict(g) for g in _graphs_of(code).values()]})
    except (OSError, FogenError):    # a cache that cannot be written costs the next run an emission only
        pass

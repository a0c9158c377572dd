"""Stage 4: Derivation -> C sources (`generated/<name>/`).

The derived expressions are compiled to CasADi SX graphs (casadi_graph.py),
printed as straight-line C in the chosen precision (cprinter.py) and placed
into Jinja templates (templates/*.j2; their typed contexts: context.py; the
build's options, printer and templates: CBackend). Every symbol carries the
spec name as prefix; work memory is owned by the caller (`<NAME>_WORK_SIZE` reals), so
several controllers link into one firmware and nothing is allocated.

Output is deterministic: the same spec and options give the same bytes, on
any machine. A build whose inputs hash to the stamp of an intact output folder
writes nothing (acados-style skip; fogen.codegen.output).
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import sympy as sp

from fogen import __version__
from fogen.codegen.casadi_graph import compile_function
from fogen.codegen.functions import function_table
from fogen.codegen.ir import GraphFunction
from fogen.codegen.manifest import GainSlot, Manifest, Scheme
from fogen.codegen.manifest import Slot as MSlot
from fogen.codegen.output import differences, seal, write  # noqa: F401  (write: re-exported)
from fogen.codegen.context import (ControllerContext, design_constants, function_context, gain_context,
                                   reference_context, step_context)
from fogen.codegen.signatures import (
    CSignature,
    controller_signatures,
    expression_signature,
    reference_signatures,
    reference_simulation_signatures,
    simulation_signatures,
    status_codes,
    wrap_c,
    wrapper_signatures,
)
from fogen.codegen.cprinter import CPrinter
from fogen.codegen.templates import TEMPLATE_DIR, fields_of, template_env
from fogen.design.derive import Derivation
from fogen.design.model import PlantModel
from fogen.core.errors import FogenError
from fogen.frontend.schema import DEFAULT_SUBSTEPS
from fogen.toolchain.compilers import C_WARNINGS, CORTEX_M4_CPU, FIRMWARE_CODEGEN, WARNINGS

TEMPLATES = ("controller.h.j2", "controller.c.j2", "Makefile.j2")
#: Firmware integration beside the C (docs/firmware.md): CMake project, arm-none-eabi
#: toolchain file and the example main_<name>.c (the last only with a controller step).
CMAKE_TEMPLATES = ("CMakeLists.txt.j2", "arm-none-eabi.cmake.j2")
EXAMPLE_TEMPLATE = "main.c.j2"
TOOLCHAIN_FILE = "arm-none-eabi.cmake"
SUBSTEPS = DEFAULT_SUBSTEPS                    # default plant nodes per sample of the sampled driver


@dataclass(frozen=True)
class EmittedCode:
    name: str
    precision: str
    build_hash: str
    files: dict[str, str]                   # file name -> text
    functions: tuple[GraphFunction, ...]
    sizes: dict[str, int] = field(default_factory=dict)   # NX, NEST, ... as in the header
    manifest: Manifest | None = None                      # what <name>.json says


def controller_functions(ctrl: Derivation, precision: str) -> tuple[GraphFunction, ...]:
    """The expression functions of the table, compiled."""
    return tuple(compile_function(ctrl.dag, fs, precision) for fs in function_table(ctrl))


#: The packages whose source shapes the emitted files (the study, sweeps and the CLI do not),
#: and single modules of other packages that do (the Makefile's flags).
_SHAPING_PACKAGES = ("core", "frontend", "design", "fractional", "codegen")
_SHAPING_MODULES = ("toolchain/compilers.py",)


def shaping_sources(package: Path | None = None) -> list[tuple[str, Path]]:
    """(name, path) of every fogen source file the emitted bytes depend on, sorted."""
    package = Path(package) if package is not None else Path(__file__).resolve().parent.parent
    out = [(f"{sub}/{src.relative_to(package / sub)}", src)
           for sub in _SHAPING_PACKAGES for src in sorted((package / sub).rglob("*.py"))]
    out += [(rel, package / rel) for rel in _SHAPING_MODULES]
    return out


def build_hash(m: PlantModel, precision: str, history: str, substeps: int = SUBSTEPS,
               package: Path | None = None, templates: Path | None = None) -> str:
    """Hash of everything the emitted files depend on: the resolved model (every
    dataclass field, generically: a caller may override design values), the
    options, fogen's version, the templates and the source that shapes the
    output (`shaping_sources`; `package`/`templates` point elsewhere for a
    test). Computable before the (slow) derivation."""
    h = hashlib.sha256()
    h.update(f"fogen {__version__}\n{precision}/{history}/{substeps}\n".encode())
    h.update(_canonical(m).encode())
    for src in sorted(Path(templates or TEMPLATE_DIR).glob("*.j2")):
        h.update(src.name.encode() + b"\n" + src.read_bytes())
    h.update(code_digest(shaping_sources(package)).encode())
    return h.hexdigest()


_CODE_DIGESTS: dict[str, str] = {}


def code_digest(sources: list[tuple[str, Path]]) -> str:
    """SHA-256 over (name, code_text) of the sources: a change of code changes it, an edit of
    a comment or docstring does not. Cached by the files' bytes, in the process and in
    $FOGEN_CACHE/code (stripping a hundred modules costs about a second)."""
    from fogen.fractional.scheme_cache import json_entry_path, load_json, store_json

    texts = [(name, src.read_bytes()) for name, src in sources]
    raw = hashlib.sha256(b"".join(name.encode() + b"\n" + data + b"\0" for name, data in texts)).hexdigest()
    hit = _CODE_DIGESTS.get(raw)
    if hit is not None:
        return hit
    key = {"format": 1, "sources": raw}
    try:
        path = json_entry_path("code", key)
        hit = load_json(path, key)
    except FogenError:               # an unusable cache folder: compute as if nothing were cached
        path, hit = None, None
    if not isinstance(hit, str):
        h = hashlib.sha256()
        for name, data in texts:
            h.update(name.encode() + b"\n" + code_text(data.decode("utf-8")).encode() + b"\0")
        hit = h.hexdigest()
        if path is not None:
            try:
                store_json(path, key, hit)
            except (OSError, FogenError):
                pass
    _CODE_DIGESTS[raw] = hit
    return hit


def code_text(text: str) -> str:
    """A module's source as code only: comments and blank lines removed, each docstring
    replaced by `...` at its indent, trailing spaces stripped (positions from tokenize and
    ast, which do not depend on the Python version; the text is the file's own)."""
    import ast
    import io
    import tokenize

    drop: set[int] = set()                 # 0-based lines of docstrings
    stub: dict[int, str] = {}              # first line of each: `...` at its indent (the body stays valid)
    for node in ast.walk(ast.parse(text)):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)
                and body[0].lineno > getattr(node, "lineno", 0)):      # not on the def line itself
            drop.update(range(body[0].lineno - 1, body[0].end_lineno))
            stub[body[0].lineno - 1] = " " * body[0].col_offset + "..."
    cut: dict[int, int] = {}               # 0-based line -> column where a comment starts
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.COMMENT:
            cut[tok.start[0] - 1] = tok.start[1]
    kept = []
    for k, line in enumerate(text.splitlines()):
        if k in drop:
            if k in stub:
                kept.append(stub[k])
            continue
        line = line[:cut[k]] if k in cut else line
        if line.strip():
            kept.append(line.rstrip())
    return "\n".join(kept) + "\n"


def _canonical(value) -> str:
    """A deterministic text of a (nested) dataclass value: sympy objects by srepr."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        inner = ", ".join(f"{f.name}={_canonical(getattr(value, f.name))}" for f in dataclasses.fields(value))
        return f"{type(value).__name__}({inner})"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_canonical(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_canonical(k)}: {_canonical(v)}" for k, v in sorted(value.items(), key=repr)) + "}"
    if isinstance(value, sp.Basic):
        return sp.srepr(value)
    return repr(value)


def stamp_matches(out_dir: Path, name: str, build: str) -> bool:
    """True when out_dir holds exactly the files of the build `build` (fogen.codegen.output)."""
    return not differences(out_dir, name, build)


@dataclass(frozen=True)
class CBackend:
    """The options of one C build: the names (prefix, its scalar type), the precisions, the
    printer of the expressions, the sampled driver's substeps, the build-system flags
    (from fogen.toolchain.compilers) and the templates it renders (`outputs`; all in
    fogen.codegen.templates' one environment)."""

    prefix: str
    precision: str
    history: str
    substeps: int
    printer: CPrinter
    make: dict
    cmake: dict

    @property
    def real(self) -> str:
        return f"{self.prefix}_real"

    def outputs(self, with_step: bool) -> tuple[tuple[str, str], ...]:
        """(template, file) of every rendered file, in order: the C and the Makefile, the CMake
        files, and with a controller step the example main_<name>.c."""
        files = (f"{self.prefix}.h", f"{self.prefix}.c", "Makefile", "CMakeLists.txt", TOOLCHAIN_FILE)
        out = tuple(zip((*TEMPLATES, *CMAKE_TEMPLATES), files))
        return out + (((EXAMPLE_TEMPLATE, f"main_{self.prefix}.c"),) if with_step else ())

    @classmethod
    def of(cls, m: PlantModel, precision: str | None = None, history: str | None = None,
           substeps: int | None = None) -> "CBackend":
        """The backend of model m (defaults: the spec's precision, history = precision, SUBSTEPS)."""
        precision = precision or m.precision
        history = history or precision
        if history not in ("double", "float"):
            raise FogenError(f"history precision must be double or float, got {history!r}")
        substeps = SUBSTEPS if substeps is None else int(substeps)
        if substeps < 1:
            raise FogenError(f"substeps must be a positive integer, got {substeps}")
        return cls(m.name, precision, history, substeps, CPrinter(precision, f"{m.name}_real"),
                   _make_flags(), _cmake_flags())


def emit(ctrl: Derivation, precision: str | None = None, history: str | None = None,
         substeps: int | None = None) -> EmittedCode:
    """Render the C of `ctrl`. precision: scalar type (default the spec's);
    history: type of the integrator history (default = precision); substeps:
    plant nodes per controller sample in the sampled simulation driver
    (default SUBSTEPS)."""
    m = ctrl.model
    be = CBackend.of(m, precision, history, substeps)
    prefix, real, printer, precision, history = be.prefix, be.real, be.printer, be.precision, be.history
    functions = controller_functions(ctrl, precision)
    bh = build_hash(m, precision, history, be.substeps)
    bodies = [printer.body(f) for f in functions]
    sizes = {"NX": m.n, "NEST": m.n_est, "NTHETA": m.n_theta,
             "WORK_SIZE": max([1, *(b.work_size for b in bodies)])}
    if m.gains:
        sizes["NGAINS"] = len(m.gains)
    step = step_context(m, printer, real, precision, history, sizes, be.substeps)
    signatures = _signatures(functions, step is not None, m.runtime_gains)
    status = status_codes(m.runtime_gains, m.region is not None and m.region.guard and step is not None)
    ref = reference_context(m, history) if step is not None else None
    if ref is not None:
        sizes.update(REF_WINDOW=ref.K, REF_MODES=ref.M)
    context = fields_of(ControllerContext(
        step=step, prefix=prefix, PREFIX=prefix.upper(), real=real, precision=precision, history=history,
        model=m, version=__version__, spec_hash=m.spec_hash, build_hash=bh, sizes=sizes,
        functions=tuple(function_context(printer, f, b, sig, prefix) for f, b, sig in zip(functions, bodies, signatures)),
        literal=printer.literal, libm=printer.libm, design=design_constants(m, printer), status=tuple(status.items()),
        gains=gain_context(m, printer) if m.gains else None,
        make=be.make, ref=ref, cmake=be.cmake, toolchain_file=TOOLCHAIN_FILE,
        proto={sig.name: sig.wrapped(prefix, real) for sig in signatures},
        sig={sig.name: sig for sig in signatures}, finite=step.finite if step is not None else None))
    env = template_env()
    wrapping = {f"{prefix}.h": _wrap_body, f"{prefix}.c": _wrap_body, f"main_{prefix}.c": _wrap_example}
    files = {}
    for tpl, out in be.outputs(step is not None):
        text = env.get_template(tpl).render(template=tpl, **context)
        files[out] = wrapping[out](text) if out in wrapping else text
    manifest = _manifest(m, precision, history, bh, sizes, signatures, step, status)
    files[f"{prefix}.json"] = seal(manifest.to_json(), files)      # every file's sha256, and its own
    return EmittedCode(prefix, precision, bh, files, functions, sizes, Manifest.from_json(files[f"{prefix}.json"]))


def _wrap_body(text: str) -> str:
    """The C at WIDTH columns (fogen.codegen.signatures.wrap_c); the banner (templates/banner.j2,
    up to its closing line) stays as it is."""
    lines = text.split("\n")
    end = next(k for k, line in enumerate(lines) if line.rstrip().endswith("*/")) + 1
    return "\n".join(lines[:end]) + "\n" + wrap_c("\n".join(lines[end:]))


def _make_flags() -> dict[str, str]:
    """The emitted Makefile's flags, from the one registry (fogen.toolchain.compilers)."""
    return {"CFLAGS": " ".join(("-std=c99", "-O2", *WARNINGS, *C_WARNINGS)),
            "ARM_CFLAGS": " ".join(("-std=c99", *CORTEX_M4_CPU, *FIRMWARE_CODEGEN, *WARNINGS, *C_WARNINGS))}


def _wrap_example(text: str) -> str:
    """_wrap_body for the example, whose C has string literals (wrap_c would break inside
    them): a line with a string literal stays as the template writes it."""
    lines = text.split("\n")
    end = next(k for k, line in enumerate(lines) if line.rstrip().endswith("*/")) + 1
    return "\n".join(lines[:end] + [line if '"' in line else wrap_c(line) for line in lines[end:]])


def _cmake_flags() -> dict[str, str]:
    """The flags of the emitted CMake files (CMake lists), from fogen.toolchain.compilers:
    the strict warnings (the C standard comes from the C_STANDARD property) and the
    Cortex-M4F code generation of the toolchain file."""
    strict = (*WARNINGS, *C_WARNINGS)
    return {"STRICT": "\n    ".join(" ".join(strict[k:k + 4]) for k in range(0, len(strict), 4)),
            "CPU": " ".join(CORTEX_M4_CPU), "FIRMWARE": " ".join((*CORTEX_M4_CPU, *FIRMWARE_CODEGEN))}


def _signatures(functions, with_step: bool, gains: bool = False) -> tuple[CSignature, ...]:
    """Every public C function of the build, in header order."""
    out = [expression_signature(f) for f in functions] + list(wrapper_signatures(gains))
    if with_step:
        out += [*controller_signatures(gains), *reference_signatures(), *simulation_signatures(gains),
                *reference_simulation_signatures()]
    return tuple(out)


def _manifest(m: PlantModel, precision: str, history: str, bh: str, sizes: dict, signatures, step,
              status: dict) -> Manifest:
    P = m.name.upper()
    gains = tuple(GainSlot(g.name, k, f"{P}_GAIN_{g.name.upper()}", g.meaning, float(g.default), g.rule, g.block)
                  for k, g in enumerate(m.gains))
    m = m.constant()                     # the design values (with runtime gains: the defaults)

    def floats(v):
        return [float(x) for x in v]

    schemes = ()
    if step is not None:
        def one(instance, scheme, dim, graded, guard):
            return Scheme(instance, dim, float(scheme.alpha), float(scheme.h), scheme.K, scheme.M,
                          float(scheme.horizon), float(scheme.valid_horizon), float(scheme.tol),
                          bool(graded and scheme.graded is not None), guard)
        guard = f"{P}_NO_SIM"
        schemes = (one("ctrl", step.scheme, m.n_est, False, ""),
                   one("sim", step.scheme, m.n + m.n_est, True, guard),
                   one("plant", step.plant_scheme, m.n, False, guard))
    return Manifest(
        name=m.name, precision=str(precision), history=str(history), fogen_version=__version__,
        spec_hash=m.spec_hash, build_hash=bh,
        files={"header": f"{m.name}.h", "source": f"{m.name}.c", "makefile": "Makefile",
               "manifest": f"{m.name}.json", "cmake": "CMakeLists.txt", "cmake_toolchain_arm": TOOLCHAIN_FILE,
               **({"example": f"main_{m.name}.c"} if step is not None else {})},
        sizes=dict(sizes), alpha=float(m.alpha), h=m.h, substeps=step.substeps if step else None,
        g_min=step.g_min if step else None,
        status={k: v for k, (v, _) in status.items()} if step else {},
        states=tuple(x.name for x in m.x),
        estimates=tuple(MSlot(s.name, k, f"{P}_EST_{s.name.upper()}", s.meaning) for k, s in enumerate(m.estimates)),
        theta=tuple(MSlot(s.name, k, f"{P}_THETA_{s.name.upper()}", s.meaning) for k, s in enumerate(m.theta_slots)),
        design={"c": floats(m.c), "Gamma": [[floats(row) for row in G.tolist()] for G in m.Gamma],
                "lambda": floats(m.lam), "eta": float(m.eta), "a": float(m.a), "eps_min": float(m.eps_min),
                "robust": str(m.robust), "chain_rule": str(m.chain_rule),
                "saturation": m.saturation,
                "u_max": None if m.u_max is None else float(m.u_max),
                "rate_max": None if m.rate_max is None else float(m.rate_max),
                "aux_gain": None if m.aux_gain is None else float(m.aux_gain),
                "region": None if m.region is None else {
                    "x": [list(b) for b in m.region.x], "r": list(m.region.r),
                    "estimates": [list(b) for b in m.region.est], "guard": bool(m.region.guard)}},
        functions=signatures, schemes=schemes,
        generator=f"Generated by fogen {__version__} (fogen.codegen.manifest) -- do not edit; "
                  "regenerate with `fogen build <spec.yaml>`",
        gains=gains,
    )

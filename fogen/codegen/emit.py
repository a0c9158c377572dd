"""Stage 4: Controller -> C sources (`generated/<name>/`).

The derived expressions are compiled to CasADi SX graphs (casadi_graph.py),
printed as straight-line C in the chosen precision (cprinter.py) and placed
into Jinja templates (templates/*.j2). Every symbol carries the spec name as
prefix; work memory is owned by the caller (`<NAME>_WORK_SIZE` reals), so
several controllers link into one firmware and nothing is allocated.

Output is deterministic: the same spec and options give the same bytes, on
any machine. A build whose inputs hash to the stamp of an intact output folder
writes nothing (acados-style skip; fogen.codegen.output).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import jinja2
import sympy as sp

from fogen import __version__
from fogen.codegen.casadi_graph import compile_function
from fogen.codegen.functions import function_table
from fogen.codegen.ir import GraphFunction
from fogen.codegen.manifest import GainSlot, Manifest, Scheme
from fogen.codegen.manifest import Slot as MSlot
from fogen.codegen.output import differences, seal, write  # noqa: F401  (write: re-exported)
from fogen.codegen.signatures import (
    CSignature,
    controller_signatures,
    expression_signature,
    reference_signatures,
    reference_simulation_signatures,
    simulation_signatures,
    status_codes,
    wrap,
    wrap_c,
    wrapper_signatures,
)
from fogen.codegen.cprinter import CPrinter
from fogen.design.derive import Controller
from fogen.design.model import PlantModel
from fogen.core.errors import FogenError
from fogen.core.precision import Precision
from fogen.frontend.schema import DEFAULT_SUBSTEPS
from fogen.fractional.c_render import TableSet, c_table, integrator_doc, render_core
from fogen.fractional.differentiator import MODE_FLUSH, design_differentiator
from fogen.fractional.fixed_memory import design_scheme
from fogen.core.resources import templates_dir
from fogen.toolchain.compilers import C_WARNINGS, CORTEX_M4_CPU, FIRMWARE_CODEGEN, WARNINGS

TEMPLATE_DIR = templates_dir()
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


def controller_functions(ctrl: Controller, precision: str) -> tuple[GraphFunction, ...]:
    """The expression functions of the table, compiled."""
    return tuple(compile_function(ctrl.dag, fs, precision) for fs in function_table(ctrl))


@functools.lru_cache(maxsize=1)
def _template_env() -> jinja2.Environment:
    """One environment per process: it compiles each template once (jinja reloads a changed file)."""
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)), keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
    )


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
    for name, src in shaping_sources(package):
        h.update(name.encode() + b"\n" + src.read_bytes())
    return h.hexdigest()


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


def emit(ctrl: Controller, precision: str | None = None, history: str | None = None,
         substeps: int | None = None) -> EmittedCode:
    """Render the C of `ctrl`. precision: scalar type (default the spec's);
    history: type of the integrator history (default = precision); substeps:
    plant nodes per controller sample in the sampled simulation driver
    (default SUBSTEPS)."""
    m = ctrl.model
    precision = precision or m.precision
    prefix = m.name
    real = f"{prefix}_real"
    printer = CPrinter(precision, real)
    history = history or precision
    if history not in ("double", "float"):
        raise FogenError(f"history precision must be double or float, got {history!r}")
    substeps = SUBSTEPS if substeps is None else int(substeps)
    if substeps < 1:
        raise FogenError(f"substeps must be a positive integer, got {substeps}")
    functions = controller_functions(ctrl, precision)
    bh = build_hash(m, precision, history, substeps)
    bodies = [printer.body(f) for f in functions]
    sizes = {"NX": m.n, "NEST": m.n_est, "NTHETA": m.n_theta,
             "WORK_SIZE": max([1, *(b.work_size for b in bodies)])}
    if m.gains:
        sizes["NGAINS"] = len(m.gains)
    step = _step_context(m, printer, real, precision, history, sizes, substeps)
    signatures = _signatures(functions, step is not None, m.runtime_gains)
    status = status_codes(m.runtime_gains, m.region is not None and m.region.guard and step is not None)
    ref = _ref_context(m, history) if step is not None else None
    if ref is not None:
        sizes.update(REF_WINDOW=ref["K"], REF_MODES=ref["M"])
    env = _template_env()
    context = dict(
        step=step, prefix=prefix, PREFIX=prefix.upper(), real=real, precision=precision, history=history,
        model=m, version=__version__, spec_hash=m.spec_hash, build_hash=bh, sizes=sizes,
        functions=[_render_data(printer, f, b, sig, prefix) for f, b, sig in zip(functions, bodies, signatures)],
        literal=printer.literal, libm=printer.libm, design=_design_constants(m, printer), status=list(status.items()),
        gains=_gain_context(m, printer) if m.gains else None,
        make=_make_flags(), ref=ref, cmake=_cmake_flags(), toolchain_file=TOOLCHAIN_FILE,
        proto={sig.name: sig.wrapped(prefix, real) for sig in signatures},
        sig={sig.name: sig for sig in signatures},
    )
    files = {}
    for tpl, out in zip(TEMPLATES, (f"{prefix}.h", f"{prefix}.c", "Makefile")):
        text = env.get_template(tpl).render(template=tpl, **context)
        files[out] = text if out == "Makefile" else _wrap_body(text)
    for tpl, out in zip(CMAKE_TEMPLATES, ("CMakeLists.txt", TOOLCHAIN_FILE)):
        files[out] = env.get_template(tpl).render(template=tpl, **context)
    if step is not None:
        files[f"main_{prefix}.c"] = _wrap_example(env.get_template(EXAMPLE_TEMPLATE).render(
            template=EXAMPLE_TEMPLATE, **context))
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


def _ref_context(m: PlantModel, history: str) -> dict:
    """The on-target differentiator of the reference (<name>_ref_*, templates/ref.*.j2): the
    scheme of fogen.fractional.differentiator for the build's alpha, h, horizon and tol,
    its tables in the history type (the literals denote the twin's values exactly)."""
    s = design_differentiator(float(m.alpha), float(m.h), float(m.horizon), float(m.tol))
    hist = CPrinter(history, f"{m.name}_hist_real").literal

    def table(values) -> str:
        return c_table(values, hist)

    out = dict(scheme=s, classical=s.classical, K=s.K, M=s.M, memory=s.memory_per_state,
               horizon_steps=int(min(s.horizon_steps, 2 ** 32 - 1)), tol_text="%.1e" % s.tol,
               valid_text="%g" % s.valid_horizon, fit_text="%g" % s.fit_horizon,
               err_text="%.2e" % s.kernel_rel_err)
    if s.classical:
        out.update(inv_h=hist(s.b[0]))
    else:
        out.update(b=table(s.b), F=table(s.F), B=table(s.B), tiny=hist(MODE_FLUSH))
    return out


def _design_constants(m: PlantModel, printer: CPrinter) -> list[tuple[str, str, str]]:
    """(name, value, meaning) of the design constants, for the header's comment block: the
    values are built into the expression functions (with runtime gains: the defaults), so
    they are no macros a caller could edit apart from the code."""
    lit = printer.literal
    m = m.constant()
    out = [(f"c_{i}", lit(float(c)), "") for i, c in enumerate(m.c, start=1)]
    out += [(f"lambda_{i}", lit(float(v)), "") for i, v in enumerate(m.lam, start=1)]
    for i, G in enumerate(m.Gamma, start=1):
        vals = ", ".join(lit(float(v)) for v in G)
        out.append((f"Gamma_{i}", "{ " + vals + " }", f"{G.rows} x {G.cols} row-major"))
    out += [("eta", lit(float(m.eta)), ""), ("a", lit(float(m.a)), "eps(t) = exp(-a t)"),
            ("eps_min", lit(float(m.eps_min)), "eps floor; 0: the paper")]
    if m.D_max is not None:
        out.append(("D_max", lit(float(m.D_max)), "D_hat is kept in [0, D_max]: projection through its history"))
    if m.dead_zone_width is not None:
        out.append(("dead_zone", lit(float(m.dead_zone_width)), "the z_n-driven laws stop for |z_n| <= dead_zone"))
    return out


def _signatures(functions, with_step: bool, gains: bool = False) -> tuple[CSignature, ...]:
    """Every public C function of the build, in header order."""
    out = [expression_signature(f) for f in functions] + list(wrapper_signatures(gains))
    if with_step:
        out += [*controller_signatures(gains), *reference_signatures(), *simulation_signatures(gains),
                *reference_simulation_signatures()]
    return tuple(out)


def _gain_context(m: PlantModel, printer: CPrinter) -> dict:
    """What the templates need for a runtime-gain build (docs/method.md#runtime-gains): the
    layout macros with their defaults, the ranges of gains that must be > 0 and the Gamma_i
    blocks checked by Cholesky."""
    P = m.name.upper()
    slots = [dict(macro=f"{P}_GAIN_{g.name.upper()}", index=k, meaning=g.meaning,
                  default=printer.literal(float(g.default)), rule=g.rule) for k, g in enumerate(m.gains)]
    positive, start = [], None
    for k, g in enumerate([*m.gains, None]):
        if g is not None and g.rule == "positive":
            start = k if start is None else start
        elif start is not None:
            positive.append((start, k))
            start = None
    blocks = [dict(i=i, q=G.rows, first=f"{P}_GAIN_GAMMA{i}_1_1") for i, G in enumerate(m.Gamma, start=1)]
    return dict(slots=slots, positive=positive, blocks=blocks, q_max=max(G.rows for G in m.Gamma),
                sqrt=printer.libm("sqrt"))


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
        schemes = (one("ctrl", step["scheme"], m.n_est, False, ""),
                   one("sim", step["scheme"], m.n + m.n_est, True, guard),
                   one("plant", step["plant_scheme"], m.n, False, guard))
    return Manifest(
        name=m.name, precision=str(precision), history=str(history), fogen_version=__version__,
        spec_hash=m.spec_hash, build_hash=bh,
        files={"header": f"{m.name}.h", "source": f"{m.name}.c", "makefile": "Makefile",
               "manifest": f"{m.name}.json", "cmake": "CMakeLists.txt", "cmake_toolchain_arm": TOOLCHAIN_FILE,
               **({"example": f"main_{m.name}.c"} if step is not None else {})},
        sizes=dict(sizes), alpha=float(m.alpha), h=m.h, substeps=step["substeps"] if step else None,
        g_min=step["g_min"] if step else None,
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


def _step_context(m, printer: CPrinter, real: str, precision: str, history: str, sizes: dict,
                  substeps: int) -> dict | None:
    """The integrator, the step and the simulation drivers, when a sampling period is known.

    One integrator implementation serves three table sets: the controller's
    (step h, plain start: every node is a sample), the joint simulation's
    (step h, graded start-up) and the sampled plant's (step h / substeps,
    plain start); the last two only in simulation builds (not <NAME>_NO_SIM).
    The integrator history has its own type, `<name>_hist_real`: by default
    the scalar type. A float build with history = "double" is 3e-8 from the
    all-double build instead of 9e-5 (docs/integrator.md) but needs double
    arithmetic (soft-float on a Cortex-M4F)."""
    if m.h is None:
        return None
    P = m.name.upper()
    scheme = design_scheme(m.alpha, m.h, m.horizon, m.tol, graded_startup=True)
    plant = design_scheme(m.alpha, m.h / substeps, m.horizon, m.tol, graded_startup=False)
    hist = f"{m.name}_hist_real"
    hist_literal = CPrinter(history, hist).literal
    guard = f"{P}_NO_SIM"
    sets = [TableSet("ctrl", scheme, False, None, "the controller's adaptive laws: step h, plain start"),
            TableSet("sim", scheme, True, guard, "the joint closed-loop simulation: step h, graded start-up"),
            TableSet("plant", plant, False, guard, f"the sampled plant: step h / {substeps}, plain start")]
    core = f"{m.name}_fi"
    region_guard = m.region is not None and m.region.guard
    source = render_core(core, real, hist, sets, hist_literal, next_time_guard=guard, define_sub_max=False,
                         clamp=m.D_max is not None or region_guard)
    doc = integrator_doc(core, scheme, hist, "ctrl (the controller's estimates), sim (joint closed loop), "
                         "plant (sampled plant)")
    sub_max = scheme.graded.m if (scheme.graded is not None and not scheme.classical) else 1
    sizes.update(CTRL_FI_HIST_PER_STATE=scheme.memory_per_state, SUBSTEPS=substeps,
                 PLANT_FI_HIST_PER_STATE=plant.memory_per_state, SIM_LOG=1 + m.n + m.n_est,
                 SMP_LOG=3 + m.n + m.n_est)
    # D_max of the history clamp: the literal of the law's min(max(D_hat, 0), D_max), or with
    # runtime gains the controller's current value (never a macro the law does not read)
    d_max_gain = f"{P}_GAIN_D_MAX" if m.gains and m.D_max is not None else None
    d_max = None if m.D_max is None else printer.literal(float(m.numeric(m.D_max)))
    return dict(fi_source=source, fi_doc=doc, scheme=scheme, plant_scheme=plant, h=m.h,
                g_min=Precision(precision).g_min, fabs=printer.libm("fabs"), floor=printer.libm("floor"),
                substeps=substeps,
                sub_max=sub_max, classical=scheme.classical,
                finite=_finite_test(precision),
                d_max=d_max,
                d_max_ctrl=f"c->gains.v[{d_max_gain}]" if d_max_gain else d_max,
                d_max_sim=f"s->gains.v[{d_max_gain}]" if d_max_gain else d_max,
                region=_region_context(m, printer) if region_guard else None,
                rate_max=printer.literal(float(m.rate_max)) if m.rate_max is not None else None)


def _region_context(m, printer: CPrinter) -> dict:
    """The region guard's box (docs/method.md#region-guard): literals of x's bounds and r's."""
    return dict(x_lo=", ".join(printer.literal(lo) for lo, _ in m.region.x),
                x_hi=", ".join(printer.literal(hi) for _, hi in m.region.x),
                r_lo=printer.literal(m.region.r[0]), r_hi=printer.literal(m.region.r[1]))


def _finite_test(precision: str) -> dict[str, str]:
    """The IEEE 754 bit pattern test of finiteness (immune to -ffast-math)."""
    if precision == "double":
        return {"bits": "uint64_t", "mask": "UINT64_C(0x7FF0000000000000)", "size": "8"}
    return {"bits": "uint32_t", "mask": "UINT32_C(0x7F800000)", "size": "4"}


def _render_data(printer: CPrinter, f: GraphFunction, body, sig: CSignature, prefix: str) -> dict:
    """What the templates need to print one function: its definition head, and its
    body as parts (static functions taking only the ports they touch)."""
    all_in = range(len(f.inputs))
    parts = []
    used_in: set[int] = set()
    for k, part in enumerate(body.parts):
        used_in.update(part.inputs)
        params = ([printer.parameter(f.inputs[i], output=False) for i in part.inputs]
                  + [(f"{printer.real} *{f.outputs[o].name}" if f.outputs[o].scalar
                      else printer.parameter(f.outputs[o], output=True)) for o in part.outputs]
                  + [f"{printer.real} work[{prefix.upper()}_WORK_SIZE]"])
        name = f"{prefix}_{f.name}_part{k}"
        parts.append(dict(
            name=name, statements=part.statements, head=wrap(f"static void {name}", params),
            uses_work=part.uses_work,
            args=[f.inputs[i].name for i in part.inputs] + [f.outputs[o].name for o in part.outputs] + ["work"]))
    unused = [f.inputs[k].name for k in all_in if k not in used_in]
    if len(parts) == 1 and not parts[0]["uses_work"]:
        unused.append("work")
    return dict(fn=f, head=sig.wrapped(prefix, printer.real), parts=parts, unused=unused)

"""The files of an FMU: the C of sources/ and the XML, rendered from templates/fmu/.

    render(interface, code, disturbance) -> FmuFiles

sources/ holds everything a rebuild needs: the emitted controller (`<name>.c/.h`,
unchanged), the FMI-independent model (`<id>_model.c/.h`), the FMI glue
(`<id>_fmi2.c` or `<id>_fmi3.c`), for the plant its integrator on h / M
(`<name>_plant_fi.c/.h`, fogen.codegen.integrator_c) and the FMI headers, which are
taken from the installed fmpy (`fmpy/c-code`) at export time and not kept in
fogen's repository; FMI 3 adds sources/buildDescription.xml.
"""

from __future__ import annotations

import functools
import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path

import jinja2
import sympy as sp

from fogen import __version__
from fogen.codegen.casadi_graph import compile_function
from fogen.codegen.cprinter import CPrinter
from fogen.codegen.emit import EmittedCode
from fogen.codegen.ir import FunctionSpec, Port
from fogen.codegen.signatures import TAKEN, wrap, wrap_c
from fogen.core.errors import FogenError, InternalError
from fogen.core.resources import templates_dir
from fogen.core.symbols import TIME
from fogen.design.dag import ExprDAG
from fogen.fmu.interface import Interface, Variable
from fogen.codegen.integrator_c import render_integrator
from fogen.fractional.fixed_memory import design_scheme

#: The FMI headers of each version, as fmpy ships them (fmpy/c-code).
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
TEMPLATES = ("banner.j2", "model.h.j2", "model.c.j2", "controller_model.c.j2", "plant_model.c.j2", "fmi2.c.j2",
             "fmi3.c.j2", "modelDescription2.xml.j2", "modelDescription3.xml.j2", "buildDescription.xml.j2")


class FmiHeadersMissing(FogenError):
    """fmpy (the [fmu] extra) is not installed: the FMI headers come from it."""


@dataclass(frozen=True)
class FmuFiles:
    """What goes into the .fmu besides the binary."""

    identifier: str
    model_description: str
    sources: dict[str, str]             # sources/<name> -> text (fogen's files)
    fmi_headers: dict[str, bytes]       # sources/<name> -> bytes (fmpy's FMI headers, third party)
    compiled: tuple[str, ...]           # the C files to compile, in order


def template_dir() -> Path:
    return templates_dir() / "fmu"


def fmi_header_dir() -> Path:
    """fmpy's c-code folder (the FMI 2 and 3 headers), without importing fmpy."""
    spec = importlib.util.find_spec("fmpy")
    folder = Path(spec.origin).parent / "c-code" if spec is not None and spec.origin else None
    if folder is None or not all((folder / h).is_file() for hs in FMI_HEADERS.values() for h in hs):
        raise FmiHeadersMissing("fogen fmu takes the FMI headers from fmpy, which is not installed: "
                                "pip install 'fogen[fmu]' (or pip install fmpy)")
    return folder


def fmi_headers(fmi: int) -> dict[str, bytes]:
    folder = fmi_header_dir()
    return {name: (folder / name).read_bytes() for name in FMI_HEADERS[fmi]}


@functools.lru_cache(maxsize=None)
def _env() -> jinja2.Environment:
    """The templates' environment (one per process: each template is compiled once)."""
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(template_dir())), trim_blocks=True, lstrip_blocks=True,
        keep_trailing_newline=True, undefined=jinja2.StrictUndefined,
        autoescape=jinja2.select_autoescape(enabled_extensions=("xml.j2",), default_for_string=False,
                                            default=False))
    env.globals.update(wrap=wrap, number=_number, version=__version__)
    return env


def _number(x: float) -> str:
    """A value as the XML and the C tables write it: the shortest text that reads back exactly."""
    return repr(float(x))


def _c_double(x: float) -> str:
    text = repr(float(x))
    return text if any(ch in text for ch in ".e") else text + ".0"


def _wrapped(text: str) -> str:
    """The C at fogen's line width (fogen.codegen.signatures.wrap_c) but for lines with a string
    literal (wrap_c could break inside one): they stay as the template writes them."""
    return "\n".join(line if '"' in line else wrap_c(line) for line in text.split("\n"))


def _kind(v: Variable) -> str:
    if v.causality == "parameter":
        return "TUNABLE" if v.variability == "tunable" else "FIXED"
    if v.causality == "output":
        return "INTEGER" if v.integer else "OUTPUT"
    return v.causality.upper()


def _disturbance(expr: sp.Expr, precision: str, real: str) -> tuple[list[str], bool]:
    """d(t) as C statements (`*d = ...`) through the build's CasADi graph and printer; and
    whether they read t."""
    fs = FunctionSpec("plant_disturbance", "d(t)", (Port("t", (TIME,), 1, "time", scalar=True),),
                      (Port("d", None, 1, "d(t)", scalar=True),), ((expr,),))
    body = CPrinter(precision, real).body(compile_function(ExprDAG(base=frozenset({TIME})), fs, precision),
                                         max_statements=10 ** 9)
    (part,) = body.parts
    return list(part.statements), 0 in part.inputs


def _plant_integrator(code: EmittedCode, printer: CPrinter) -> tuple[str, str]:
    """The plant's fixed-memory integrator, designed from the manifest's `plant` scheme (the tables
    the sampled driver of the build uses), as a standalone instance <name>_plant_fi."""
    m = code.manifest
    entry = next(s for s in m.schemes if s.instance == "plant")
    scheme = design_scheme(entry.alpha, entry.h, entry.horizon, entry.tol, graded_startup=False)
    if (scheme.K, scheme.M) != (entry.window, entry.modes):
        raise InternalError(f"{m.name}: the plant scheme designed again has K = {scheme.K}, M = {scheme.M}; "
                            f"the manifest says {entry.window}, {entry.modes}")
    hist = f"{m.name}_hist_real"
    return render_integrator(scheme, f"{m.name}_plant_fi", m.sizes["NX"], printer.real, hist, printer.literal,
                             hist_literal=CPrinter(m.history, hist).literal)


def render(fmu: Interface, code: EmittedCode, disturbance: sp.Expr | None = None) -> FmuFiles:
    """Every text file of the FMU of `fmu` (an Interface of `code`'s manifest). `disturbance`:
    the spec's d(t), for the plant FMU."""
    m = code.manifest
    name, ident = m.name, fmu.identifier
    plant = fmu.kind == "plant"
    printer = CPrinter(m.precision, f"{name}_real")
    env = _env()
    ctx = dict(fmu=fmu, name=name, NAME=name.upper(), id=ident, P=f"{ident}_fmu", U=f"{ident}_fmu".upper(),
               plant=plant, sizes=m.sizes, status=m.status, h_literal=_c_double(fmu.h), zero=printer.literal(0.0),
               half=printer.literal(0.5), kind=_kind,
               taken=[code for label, code in sorted(m.status.items(), key=lambda item: item[1]) if label in TAKEN],
               rate_max=None if m.design.get("rate_max") is None else printer.literal(float(m.design["rate_max"])),
               names=[f"{json.dumps(v.name)},   /* {v.vr} */" for v in fmu.variables],
               starts=[f"{_c_double(v.start or 0.0)},   /* {v.vr} {v.name} */" for v in fmu.variables])
    if fmu.runtime_gains:
        gains = [v for v in fmu.variables if v.role == "gain"]
        ctx.update(gain_slots=", ".join(str(v.slot) for v in gains),
                   gain_mirrors=", ".join(str(v.mirror) for v in gains))
    sources = {f"{name}.h": code.files[f"{name}.h"], f"{name}.c": code.files[f"{name}.c"]}
    compiled = [f"{name}.c"]
    if plant:
        if disturbance is None:
            raise InternalError("the plant FMU needs the spec's disturbance d(t)")
        statements, uses_t = _disturbance(disturbance, m.precision, printer.real)
        ctx.update(d_statements=statements, d_uses_t=uses_t, d_text=str(disturbance))
        header, source = _plant_integrator(code, printer)
        guard = f"{name.upper()}_PLANT_FI_H_INCLUDED"
        banner = env.get_template("banner.j2").render(origin="fogen.codegen.integrator_c", xml=False, **ctx)
        sources[f"{name}_plant_fi.h"] = _wrapped(f"{banner}#ifndef {guard}\n#define {guard}\n\n"
                                                 f"#include \"{name}.h\"\n{header}\n#endif /* {guard} */\n")
        sources[f"{name}_plant_fi.c"] = _wrapped(f"{banner}#include \"{name}_plant_fi.h\"\n\n{source}")
        compiled.append(f"{name}_plant_fi.c")
    glue = f"{ident}_fmi{fmu.fmi}.c"
    for template, out in (("model.h.j2", f"{ident}_model.h"), ("model.c.j2", f"{ident}_model.c"),
                          (f"fmi{fmu.fmi}.c.j2", glue)):
        sources[out] = _wrapped(env.get_template(template).render(origin=f"template fmu/{template}", xml=False,
                                                                  **ctx))
    compiled += [f"{ident}_model.c", glue]
    xml = dict(ctx, sources=compiled, xml=True)
    description = env.get_template(f"modelDescription{fmu.fmi}.xml.j2").render(
        origin=f"template fmu/modelDescription{fmu.fmi}.xml.j2", **xml)
    if fmu.fmi == 3:
        sources["buildDescription.xml"] = env.get_template("buildDescription.xml.j2").render(
            origin="template fmu/buildDescription.xml.j2", **xml)
    return FmuFiles(ident, description, sources, fmi_headers(fmu.fmi), tuple(compiled))

"""What the controller's templates (templates/controller.{h,c}.j2 and their includes) are
given: typed contexts, one per part, built from the model and the backend's printers.

    ControllerContext   every name the templates read (fogen.codegen.emit renders it)
    StepContext         the integrator, the step and the simulation drivers (a sampling period)
    GainContext         the runtime-gain layout (docs/method.md#runtime-gains)
    FunctionContext     one expression function: its head and its body's parts
    RefContext          the on-target differentiator (fogen.codegen.differentiator_c)

C text in them comes from the printers of the backend (fogen.codegen.cprinter) and the
integrator's renderer (fogen.codegen.integrator_c); the numbers from fogen.fractional.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from fogen.codegen.cprinter import CPrinter
from fogen.codegen.differentiator_c import FiniteTest, RefContext, finite_test, ref_context
from fogen.codegen.integrator_c import TableSet, integrator_doc, render_core
from fogen.codegen.ir import GraphFunction
from fogen.codegen.signatures import CSignature, wrap
from fogen.core.precision import Precision
from fogen.design.model import PlantModel
from fogen.design.modifications import MODIFICATIONS
from fogen.fractional.differentiator import design_differentiator
from fogen.fractional.fixed_memory import FixedMemoryScheme, design_scheme

__all__ = ["ControllerContext", "StepContext", "RegionContext", "GainContext", "GainMacro", "GammaBlock",
           "FunctionContext", "PartContext", "step_context", "gain_context", "function_context",
           "design_constants", "reference_context"]


@dataclass(frozen=True)
class RegionContext:
    """The region guard's box (docs/method.md#region-guard): literals of x's bounds and r's."""

    x_lo: str
    x_hi: str
    r_lo: str
    r_hi: str


@dataclass(frozen=True)
class StepContext:
    """templates/step.c.j2, sim*.j2: the integrator's C (fi_source, fi_doc), the schemes, and
    the literals and libm names the step and the drivers print."""

    fi_source: str
    fi_doc: str
    scheme: FixedMemoryScheme
    plant_scheme: FixedMemoryScheme
    h: float
    g_min: float
    fabs: str
    floor: str
    substeps: int
    sub_max: int
    classical: bool
    finite: FiniteTest
    d_max: str | None            # the literal of D_max (the law's), None without the projection
    d_max_ctrl: str | None       # the clamp's bound in the step: d_max, or the runtime gain
    d_max_sim: str | None        # the same in the simulation driver
    region: RegionContext | None
    rate_max: str | None


@dataclass(frozen=True)
class GainMacro:
    macro: str
    index: int
    meaning: str
    default: str
    rule: str


@dataclass(frozen=True)
class GammaBlock:
    i: int
    q: int
    first: str


@dataclass(frozen=True)
class GainContext:
    """A runtime-gain build: the layout macros with their defaults, the ranges of gains that
    must be > 0 and the Gamma_i blocks checked by Cholesky."""

    slots: tuple[GainMacro, ...]
    positive: tuple[tuple[int, int], ...]
    blocks: tuple[GammaBlock, ...]
    q_max: int
    sqrt: str


@dataclass(frozen=True)
class PartContext:
    """One static part of a function body, taking only the ports it touches."""

    name: str
    statements: tuple[str, ...]
    head: str
    uses_work: bool
    args: tuple[str, ...]


@dataclass(frozen=True)
class FunctionContext:
    fn: GraphFunction
    head: str
    parts: tuple[PartContext, ...]
    unused: tuple[str, ...]


@dataclass(frozen=True)
class ControllerContext:
    """Every name templates/controller.{h,c}.j2, Makefile.j2, CMake and main.c.j2 read."""

    step: StepContext | None
    prefix: str
    PREFIX: str
    real: str
    precision: str
    history: str
    model: PlantModel
    version: str
    spec_hash: str
    build_hash: str
    sizes: dict
    functions: tuple[FunctionContext, ...]
    literal: Callable[[float], str]
    libm: Callable[[str], str]
    design: tuple[tuple[str, str, str], ...]
    status: tuple
    gains: GainContext | None
    make: dict
    ref: RefContext | None
    cmake: dict
    toolchain_file: str
    proto: dict
    sig: dict
    finite: FiniteTest | None      # step.finite, for templates/finite.c.j2


def design_constants(m: PlantModel, printer: CPrinter) -> tuple[tuple[str, str, str], ...]:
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
    out += [("eta", lit(float(m.eta)), ""), ("a", lit(float(m.a)), "eps(t) = exp(-a t)")]
    for mod in MODIFICATIONS:
        out += mod.c_constants(m, lit)
    return tuple(out)


def reference_context(m: PlantModel, history: str) -> RefContext:
    """The on-target differentiator of the reference (<name>_ref_*, templates/ref.*.j2): the
    scheme of fogen.fractional.differentiator for the build's alpha, h, horizon and tol,
    its tables in the history type (the literals denote the twin's values exactly)."""
    s = design_differentiator(float(m.alpha), float(m.h), float(m.horizon), float(m.tol))
    return ref_context(s, CPrinter(history, f"{m.name}_hist_real").literal, str(m.alpha), f"{m.name.upper()}_H")


def gain_context(m: PlantModel, printer: CPrinter) -> GainContext:
    """What the templates need for a runtime-gain build (docs/method.md#runtime-gains)."""
    P = m.name.upper()
    slots = tuple(GainMacro(macro=f"{P}_GAIN_{g.name.upper()}", index=k, meaning=g.meaning,
                            default=printer.literal(float(g.default)), rule=g.rule) for k, g in enumerate(m.gains))
    positive, start = [], None
    for k, g in enumerate([*m.gains, None]):
        if g is not None and g.rule == "positive":
            start = k if start is None else start
        elif start is not None:
            positive.append((start, k))
            start = None
    blocks = tuple(GammaBlock(i=i, q=G.rows, first=f"{P}_GAIN_GAMMA{i}_1_1") for i, G in enumerate(m.Gamma, start=1))
    return GainContext(slots=slots, positive=tuple(positive), blocks=blocks, q_max=max(G.rows for G in m.Gamma),
                       sqrt=printer.libm("sqrt"))


def step_context(m: PlantModel, printer: CPrinter, real: str, precision: str, history: str, sizes: dict,
                 substeps: int) -> StepContext | None:
    """The integrator, the step and the simulation drivers, when a sampling period is known
    (adds their sizes to `sizes`).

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
    guard = f"{P}_NO_SIM"
    sets = [TableSet("ctrl", scheme, False, None, "the controller's adaptive laws: step h, plain start"),
            TableSet("sim", scheme, True, guard, "the joint closed-loop simulation: step h, graded start-up"),
            TableSet("plant", plant, False, guard, f"the sampled plant: step h / {substeps}, plain start")]
    core = f"{m.name}_fi"
    region_guard = m.region is not None and m.region.guard
    source = render_core(core, real, hist, sets, CPrinter(history, hist).literal, next_time_guard=guard,
                         define_sub_max=False, clamp=m.D_max is not None or region_guard)
    doc = integrator_doc(core, scheme, hist, "ctrl (the controller's estimates), sim (joint closed loop), "
                         "plant (sampled plant)")
    sizes.update(CTRL_FI_HIST_PER_STATE=scheme.memory_per_state, SUBSTEPS=substeps,
                 PLANT_FI_HIST_PER_STATE=plant.memory_per_state, SIM_LOG=1 + m.n + m.n_est,
                 SMP_LOG=3 + m.n + m.n_est)
    # D_max of the history clamp: the literal of the law's min(max(D_hat, 0), D_max), or with
    # runtime gains the controller's current value (never a macro the law does not read)
    d_max = None if m.D_max is None else printer.literal(float(m.numeric(m.D_max)))
    d_max_gain = f"{P}_GAIN_D_MAX" if m.gains and m.D_max is not None else None
    region = None
    if region_guard:
        region = RegionContext(x_lo=", ".join(printer.literal(lo) for lo, _ in m.region.x),
                               x_hi=", ".join(printer.literal(hi) for _, hi in m.region.x),
                               r_lo=printer.literal(m.region.r[0]), r_hi=printer.literal(m.region.r[1]))
    return StepContext(
        fi_source=source, fi_doc=doc, scheme=scheme, plant_scheme=plant, h=m.h,
        g_min=Precision(precision).g_min, fabs=printer.libm("fabs"), floor=printer.libm("floor"),
        substeps=substeps, sub_max=scheme.graded.m if (scheme.graded is not None and not scheme.classical) else 1,
        classical=scheme.classical, finite=finite_test(precision), d_max=d_max,
        d_max_ctrl=f"c->gains.v[{d_max_gain}]" if d_max_gain else d_max,
        d_max_sim=f"s->gains.v[{d_max_gain}]" if d_max_gain else d_max, region=region,
        rate_max=printer.literal(float(m.rate_max)) if m.rate_max is not None else None)


def function_context(printer: CPrinter, f: GraphFunction, body, sig: CSignature, prefix: str) -> FunctionContext:
    """What the templates need to print one function: its definition head, and its
    body as parts (static functions taking only the ports they touch)."""
    parts = []
    used_in: set[int] = set()
    for k, part in enumerate(body.parts):
        used_in.update(part.inputs)
        params = ([printer.parameter(f.inputs[i], output=False) for i in part.inputs]
                  + [(f"{printer.real} *{f.outputs[o].name}" if f.outputs[o].scalar
                      else printer.parameter(f.outputs[o], output=True)) for o in part.outputs]
                  + [f"{printer.real} work[{prefix.upper()}_WORK_SIZE]"])
        name = f"{prefix}_{f.name}_part{k}"
        parts.append(PartContext(
            name=name, statements=tuple(part.statements), head=wrap(f"static void {name}", params),
            uses_work=part.uses_work,
            args=tuple([f.inputs[i].name for i in part.inputs] + [f.outputs[o].name for o in part.outputs] + ["work"])))
    unused = [f.inputs[k].name for k in range(len(f.inputs)) if k not in used_in]
    if len(parts) == 1 and not parts[0].uses_work:
        unused.append("work")
    return FunctionContext(fn=f, head=sig.wrapped(prefix, printer.real), parts=tuple(parts), unused=tuple(unused))

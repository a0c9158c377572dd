"""Render the fixed-memory fractional integrator as C.

One implementation serves every instance: the functions (templates/fracint.c.j2,
all `static`) take the scheme's tables, the dimension and the history as
arguments,

    <core>_init(&<core>_<set>, dim, &k, mem, y0, f0)
    <core>_next_time(&<core>_<set>, k)
    <core>_predict / _correct / _commit / _beyond_horizon(...)

so a translation unit with several instances (the controller's estimates,
the closed-loop simulation, the sampled plant) holds the code once and each
table set once.

    render_core(core, real, hist_real, sets, hist_literal, ...) -> source text
        the tables of `sets` (TableSet: a scheme with one start-up), the
        scheme objects <core>_<set.name> and the functions;
    integrator_doc(core, scheme, ...) -> comment block describing the method;
    render_integrator(scheme, fi_prefix, dim, real, hist_real, literal, hist_literal=None)
        -> (header_text, source_text): a standalone instance with a public API
        (fx_state, fx_init, ...; tests and benchmarks use it).

The source text needs <stdint.h> and no libm. `hist_literal(x)` formats
every table entry (default: `literal`). Output is deterministic.

    design_differentiator(alpha, h, horizon, tol=1e-9) -> DifferentiatorScheme
    render_differentiator(scheme, prefix, real, hist_real, literal,
                          emit_constants=True, const_prefix=None, hist_literal=None)
        -> (header_text, source_text)

renders the fixed-memory Caputo differentiator of a sampled reference
(templates/fracdiff.{h,c}.j2: `<prefix>_state`, `<prefix>_init(&s, r0)`,
`<prefix>_step(&s, r)` -> D^alpha r, `<prefix>_beyond_horizon(&s)`) with the
same conventions (tables `<const_prefix>_b/_F/_B`, shared the same way).
For a float history, bit-identity with the float twin needs literals that
denote float32(x) exactly (as fogen.codegen.cprinter's float literals do).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable

import jinja2

from fogen.fractional.differentiator import MODE_FLUSH, DifferentiatorScheme, design_differentiator
from fogen.fractional.fixed_memory import FixedMemoryScheme, design_scheme
from fogen.core.resources import templates_dir

__all__ = ["design_scheme", "render_integrator", "render_core", "integrator_doc", "TableSet",
           "FixedMemoryScheme", "double_literal", "design_differentiator", "render_differentiator",
           "DifferentiatorScheme", "c_table"]

_TEMPLATES = templates_dir()
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
UINT32_MAX = 4294967295


def double_literal(x: float) -> str:
    """repr-exact C double literal."""
    return "%.17e" % float(x)


@dataclass(frozen=True)
class TableSet:
    """One scheme with one start-up, emitted as the object <core>_<name>."""

    name: str
    scheme: FixedMemoryScheme
    graded: bool                  # the graded start-up (else the plain one: every node a multiple of h)
    guard: str | None = None      # emit inside #ifndef guard
    comment: str = ""


def _env() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(_TEMPLATES)),
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,
        autoescape=False,
    )


def c_table(values, fmt, per_line: int = 3) -> str:
    """The values as C initialiser lines, per_line to a line, each formatted by fmt."""
    vals = [fmt(float(v)) for v in values]
    lines = []
    for i in range(0, len(vals), per_line):
        lines.append("    " + ", ".join(vals[i:i + per_line]) + ",")
    return "\n".join(lines)


def _check_ident(*names: str) -> None:
    for name in names:
        if not _IDENT.match(name):
            raise ValueError(f"render_integrator: not a C identifier: {name!r}")


def render_core(core: str, real: str, hist_real: str, sets: list[TableSet] | tuple[TableSet, ...],
                hist_literal: Callable[[float], str], next_time_guard: str | None = None,
                define_sub_max: bool = True, clamp: bool = False) -> str:
    """Tables, scheme objects and the integrator functions, for every set (all of
    one order alpha). `next_time_guard`: emit <core>_next_time inside #ifndef it
    (a build without a caller of it); `define_sub_max`: define <CORE>_SUB_MAX as the
    largest start-up of the sets (False: the caller defines it); `clamp`: also emit
    <core>_clamp, the projection of one component through the history."""
    _check_ident(core, real, hist_real, *(s.name for s in sets))
    if not sets:
        raise ValueError("render_core: no table set")
    classical = sets[0].scheme.classical
    if any(s.scheme.classical != classical for s in sets):
        raise ValueError("render_core: table sets of different orders")
    blocks: list[dict] = []
    offset = 0
    placed: dict[tuple, int] = {}

    def guard_of(key_sets) -> str | None:
        guards = {s.guard for s in key_sets}
        return guards.pop() if len(guards) == 1 else None

    def place(key, comment, values, users) -> int:
        nonlocal offset
        if key in placed:
            return placed[key]
        placed[key] = offset
        blocks.append(dict(offset=offset, comment=comment, text=c_table(values, hist_literal),
                           guard=guard_of(users)))
        offset += len(values)
        return placed[key]

    schemes = []
    if not classical:
        # unguarded tables first: their offsets do not depend on a guard
        order = sorted(range(len(sets)), key=lambda k: sets[k].guard is not None)
        for k in order:
            ts = sets[k]
            s = ts.scheme
            users = [t for t in sets if t.scheme is s]
            sid = id(s)
            st = s.startup(ts.graded)
            cw = place((sid, "cw"), f"h = {s.h!r}: window weights c_0..c_{s.K - 1}", s.c, users)
            E = place((sid, "E"), f"h = {s.h!r}: E_m = exp(-lambda_m h), {s.M} modes", s.E, users)
            B = place((sid, "B"), f"h = {s.h!r}: B_m = P_m + E_m Q_m", s.B, users)
            su = [t for t in users if t.graded == ts.graded]
            start = "graded start-up" if st.graded else "plain start"
            fine = place((sid, st.m, "fine"), f"h = {s.h!r}, {start}: start-up rows",
                         [v for row in st.fine for v in row], su)
            early = place((sid, st.m, "early"), f"h = {s.h!r}, {start}: window-filling rows",
                          [v for row in st.early for v in row], su)
            G = place((sid, st.m, "G"), f"h = {s.h!r}, {start}: block -> stored modes",
                      [v for row in st.Gy for v in row], su)
            tau = place((sid, st.m, "tau"), f"h = {s.h!r}, {start}: substep times", st.tau, su) \
                if st.graded else -1
            schemes.append(dict(
                k=k, name=ts.name, guard=ts.guard, M=s.M, K=s.K, m=st.m, nb=st.nb, cw=cw, E=E, B=B,
                fine=fine, early=early, G=G, tau=tau, h=hist_literal(s.h), r_oldest=hist_literal(s.r_oldest),
                horizon_steps=int(min(s.horizon_steps, UINT32_MAX)),
                comment=ts.comment or f"h = {s.h!r}, {start}"))
        schemes.sort(key=lambda d: d["k"])
        # guards: open/close around runs of blocks with the same guard
        blocks.sort(key=lambda b: b["offset"])
        for k, b in enumerate(blocks):
            prev = blocks[k - 1]["guard"] if k else None
            nxt = blocks[k + 1]["guard"] if k + 1 < len(blocks) else None
            b["open"] = b["guard"] if b["guard"] and b["guard"] != prev else None
            b["close"] = bool(b["guard"]) and b["guard"] != nxt
    else:
        for k, ts in enumerate(sets):
            s = ts.scheme
            schemes.append(dict(k=k, name=ts.name, guard=ts.guard, M=0, K=1, m=1, nb=1, cw=0, E=0, B=0,
                                fine=0, early=0, G=0, tau=-1, h=hist_literal(s.h), r_oldest=hist_literal(0.0),
                                horizon_steps=UINT32_MAX, comment=ts.comment or f"h = {s.h!r}, alpha = 1"))
    max_m = max((ts.scheme.startup(ts.graded).m for ts in sets if not classical), default=1)
    text = _env().get_template("fracint.c.j2").render(
        P=core, U=core.upper(), real=real, hist=hist_real, classical=classical, blocks=blocks,
        schemes=schemes, next_time_guard=next_time_guard, clamp=clamp)
    if not classical and define_sub_max:
        text = f"#define {core.upper()}_SUB_MAX {max_m}   /* largest start-up block (substeps) */\n" + text
    return text


def integrator_doc(core: str, scheme: FixedMemoryScheme, hist_real: str, instances: str) -> str:
    """The comment block that describes the integrator (once per translation unit)."""
    s = scheme
    return _env().get_template("fracint.h.j2").render(
        P=core, scheme=s, hist=hist_real, instances=instances, classical=s.classical,
        alpha_text=repr(s.alpha), h_text=repr(s.h), tol_text="%.1e" % s.tol,
        kernel_err_text="%.2e" % s.kernel_rel_err, valid_text=repr(s.valid_horizon),
        fit_text=repr(s.fit_horizon), horizon_text=repr(s.horizon),
        graded=s.graded)


def render_integrator(scheme: FixedMemoryScheme, fi_prefix: str, dim: int, real: str,
                      hist_real: str, literal: Callable[[float], str],
                      hist_literal: Callable[[float], str] | None = None,
                      instances: dict[str, int] | None = None) -> tuple[str, str]:
    """Render (header_text, source_text): standalone instance(s) of `scheme` with a
    public API. `instances` (name -> dim, default {fi_prefix: dim}) share one
    implementation and one set of tables (named <fi_prefix>_fm_*)."""
    instances = dict(instances or {fi_prefix: dim})
    _check_ident(fi_prefix, real, hist_real, *instances)
    for name, d in instances.items():
        if int(d) != d or d < 1:
            raise ValueError("render_integrator: dim must be a positive integer")
    hl = hist_literal or literal
    core = f"{fi_prefix}_fm"
    sets = [TableSet("plain", scheme, False)]
    has_graded = not scheme.classical and scheme.graded is not None
    if has_graded:
        sets.append(TableSet("graded", scheme, True))
    row = scheme.memory_per_state
    ctx = dict(core=core, real=real, hist=hist_real, has_graded=has_graded, row=row, scheme=scheme,
               sub_max=scheme.graded.m if has_graded else 1, classical=scheme.classical,
               instances=[dict(P=n, U=n.upper(), dim=int(d)) for n, d in instances.items()],
               horizon_steps=int(min(scheme.horizon_steps, UINT32_MAX)))
    env = _env()
    doc = integrator_doc(core, scheme, hist_real, ", ".join(instances))
    header = doc + env.get_template("fracint_api.h.j2").render(**ctx)
    source = render_core(core, real, hist_real, sets, hl) + env.get_template("fracint_api.c.j2").render(**ctx)
    return header, source


def render_differentiator(scheme: DifferentiatorScheme, prefix: str, real: str, hist_real: str,
                          literal: Callable[[float], str], emit_constants: bool = True,
                          const_prefix: str | None = None,
                          hist_literal: Callable[[float], str] | None = None) -> tuple[str, str]:
    """Render (header_text, source_text) of the differentiator `scheme`.
    The tables are of type `hist_real`, formatted with `hist_literal`
    (default `literal`); `real` is the type of the samples and the output."""
    for name in (prefix, real, hist_real) + ((const_prefix,) if const_prefix else ()):
        if not _IDENT.match(name):
            raise ValueError(f"render_differentiator: not a C identifier: {name!r}")
    hl = hist_literal or literal
    s = scheme
    ctx = dict(
        P=prefix,
        U=prefix.upper(),
        CP=const_prefix or prefix,
        real=real,
        hist_real=hist_real,
        classical=s.classical,
        alpha_text=repr(s.alpha),
        h_text=repr(s.h),
        tol_text="%.1e" % s.tol,
        kernel_err_text="%.2e" % s.kernel_rel_err,
        valid_text=repr(s.valid_horizon),
        fit_text=repr(s.fit_horizon),
        horizon_text=repr(s.horizon),
        K=s.K,
        Mm=s.M,
        mem=s.memory_per_state,
        horizon_steps=int(min(s.horizon_steps, 4294967295)),
        emit_constants=emit_constants,
    )
    if s.classical:
        ctx.update(inv_h=hl(s.b[0]))
    else:
        ctx.update(bw=c_table(s.b, hl), Fm=c_table(s.F, hl), Bm=c_table(s.B, hl), tiny=hl(MODE_FLUSH))
    env = _env()
    header = env.get_template("fracdiff.h.j2").render(**ctx)
    source = env.get_template("fracdiff.c.j2").render(**ctx)
    return header, source

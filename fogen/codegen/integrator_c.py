"""The fixed-memory fractional integrator as C (templates/fracint*.j2).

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
        (fx_state, fx_init, ...; tests, benchmarks and the FMU's plant use it).

The source text needs <stdint.h> and no libm. `hist_literal(x)` formats every
table entry (default: `literal`); for a float history, bit-identity with the float
twin needs literals that denote float32(x) exactly (fogen.codegen.cprinter's do).
The numerics (the schemes and their tables) are fogen.fractional's; this module only
prints them. Output is deterministic.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable

from fogen.codegen.templates import render
from fogen.fractional.fixed_memory import FixedMemoryScheme

__all__ = ["render_integrator", "render_core", "integrator_doc", "TableSet", "double_literal", "c_table",
           "check_ident", "UINT32_MAX"]

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
UINT32_MAX = 4294967295


def double_literal(x: float) -> str:
    """repr-exact C double literal."""
    return "%.17e" % float(x)


def c_table(values, fmt, per_line: int = 3) -> str:
    """The values as C initialiser lines, per_line to a line, each formatted by fmt."""
    vals = [fmt(float(v)) for v in values]
    return "\n".join("    " + ", ".join(vals[i:i + per_line]) + "," for i in range(0, len(vals), per_line))


def check_ident(who: str, *names: str) -> None:
    """ValueError unless every name is a C identifier."""
    for name in names:
        if not _IDENT.match(name):
            raise ValueError(f"{who}: not a C identifier: {name!r}")


@dataclass(frozen=True)
class TableSet:
    """One scheme with one start-up, emitted as the object <core>_<name>."""

    name: str
    scheme: FixedMemoryScheme
    graded: bool                  # the graded start-up (else the plain one: every node a multiple of h)
    guard: str | None = None      # emit inside #ifndef guard
    comment: str = ""


@dataclass(frozen=True)
class TableBlock:
    """One table of the shared array <core>_tab, at `offset`, maybe inside #ifndef guard."""

    offset: int
    comment: str
    text: str                     # the initialiser lines
    guard: str | None
    open: str | None = None       # open #ifndef open before it
    close: bool = False           # close the guard after it


@dataclass(frozen=True)
class SchemeObject:
    """The scheme object <core>_<name>: sizes, offsets into the tables, step, horizon."""

    k: int
    name: str
    guard: str | None
    M: int
    K: int
    m: int
    nb: int
    cw: int
    E: int
    B: int
    fine: int
    early: int
    G: int
    tau: int
    h: str
    r_oldest: str
    horizon_steps: int
    comment: str


@dataclass(frozen=True)
class CoreContext:
    """templates/fracint.c.j2."""

    P: str
    U: str
    real: str
    hist: str
    classical: bool
    blocks: tuple[TableBlock, ...]
    schemes: tuple[SchemeObject, ...]
    next_time_guard: str | None
    clamp: bool


@dataclass(frozen=True)
class DocContext:
    """templates/fracint.h.j2: the comment block describing the method."""

    P: str
    scheme: FixedMemoryScheme
    hist: str
    instances: str
    classical: bool
    alpha_text: str
    h_text: str
    tol_text: str
    kernel_err_text: str
    valid_text: str
    fit_text: str
    horizon_text: str
    graded: object


@dataclass(frozen=True)
class Instance:
    P: str
    U: str
    dim: int


@dataclass(frozen=True)
class ApiContext:
    """templates/fracint_api.{h,c}.j2: the public API of standalone instances."""

    core: str
    real: str
    hist: str
    has_graded: bool
    row: int
    scheme: FixedMemoryScheme
    sub_max: int
    classical: bool
    instances: tuple[Instance, ...]
    horizon_steps: int


def _tables(sets, hist_literal) -> tuple[list[TableBlock], list[SchemeObject]]:
    """The table blocks (each table once, unguarded ones first) and the scheme objects."""
    blocks: list[dict] = []
    placed: dict[tuple, int] = {}
    offset = 0

    def guard_of(key_sets) -> str | None:
        guards = {s.guard for s in key_sets}
        return guards.pop() if len(guards) == 1 else None

    def place(key, comment, values, users) -> int:
        nonlocal offset
        if key not in placed:
            placed[key] = offset
            blocks.append(dict(offset=offset, comment=comment, text=c_table(values, hist_literal),
                               guard=guard_of(users)))
            offset += len(values)
        return placed[key]

    schemes = []
    for k in sorted(range(len(sets)), key=lambda k: sets[k].guard is not None):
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
        tau = place((sid, st.m, "tau"), f"h = {s.h!r}, {start}: substep times", st.tau, su) if st.graded else -1
        schemes.append(SchemeObject(
            k=k, name=ts.name, guard=ts.guard, M=s.M, K=s.K, m=st.m, nb=st.nb, cw=cw, E=E, B=B,
            fine=fine, early=early, G=G, tau=tau, h=hist_literal(s.h), r_oldest=hist_literal(s.r_oldest),
            horizon_steps=int(min(s.horizon_steps, UINT32_MAX)), comment=ts.comment or f"h = {s.h!r}, {start}"))
    schemes.sort(key=lambda d: d.k)
    blocks.sort(key=lambda b: b["offset"])
    out = []
    for k, b in enumerate(blocks):          # guards: open/close around runs of blocks with the same guard
        prev = blocks[k - 1]["guard"] if k else None
        nxt = blocks[k + 1]["guard"] if k + 1 < len(blocks) else None
        out.append(TableBlock(**b, open=b["guard"] if b["guard"] and b["guard"] != prev else None,
                              close=bool(b["guard"]) and b["guard"] != nxt))
    return out, schemes


def render_core(core: str, real: str, hist_real: str, sets: list[TableSet] | tuple[TableSet, ...],
                hist_literal: Callable[[float], str], next_time_guard: str | None = None,
                define_sub_max: bool = True, clamp: bool = False) -> str:
    """Tables, scheme objects and the integrator functions, for every set (all of
    one order alpha). `next_time_guard`: emit <core>_next_time inside #ifndef it
    (a build without a caller of it); `define_sub_max`: define <CORE>_SUB_MAX as the
    largest start-up of the sets (False: the caller defines it); `clamp`: also emit
    <core>_clamp, the projection of one component through the history."""
    check_ident("render_core", core, real, hist_real, *(s.name for s in sets))
    if not sets:
        raise ValueError("render_core: no table set")
    classical = sets[0].scheme.classical
    if any(s.scheme.classical != classical for s in sets):
        raise ValueError("render_core: table sets of different orders")
    if classical:
        blocks = []
        schemes = [SchemeObject(k=k, name=ts.name, guard=ts.guard, M=0, K=1, m=1, nb=1, cw=0, E=0, B=0, fine=0,
                                early=0, G=0, tau=-1, h=hist_literal(ts.scheme.h), r_oldest=hist_literal(0.0),
                                horizon_steps=UINT32_MAX, comment=ts.comment or f"h = {ts.scheme.h!r}, alpha = 1")
                   for k, ts in enumerate(sets)]
    else:
        blocks, schemes = _tables(sets, hist_literal)
    text = render("fracint.c.j2", CoreContext(
        P=core, U=core.upper(), real=real, hist=hist_real, classical=classical, blocks=tuple(blocks),
        schemes=tuple(schemes), next_time_guard=next_time_guard, clamp=clamp))
    if not classical and define_sub_max:
        max_m = max(ts.scheme.startup(ts.graded).m for ts in sets)
        text = f"#define {core.upper()}_SUB_MAX {max_m}   /* largest start-up block (substeps) */\n" + text
    return text


def integrator_doc(core: str, scheme: FixedMemoryScheme, hist_real: str, instances: str) -> str:
    """The comment block that describes the integrator (once per translation unit)."""
    s = scheme
    return render("fracint.h.j2", DocContext(
        P=core, scheme=s, hist=hist_real, instances=instances, classical=s.classical,
        alpha_text=repr(s.alpha), h_text=repr(s.h), tol_text="%.1e" % s.tol,
        kernel_err_text="%.2e" % s.kernel_rel_err, valid_text=repr(s.valid_horizon),
        fit_text=repr(s.fit_horizon), horizon_text=repr(s.horizon), graded=s.graded))


def render_integrator(scheme: FixedMemoryScheme, fi_prefix: str, dim: int, real: str,
                      hist_real: str, literal: Callable[[float], str],
                      hist_literal: Callable[[float], str] | None = None,
                      instances: dict[str, int] | None = None) -> tuple[str, str]:
    """Render (header_text, source_text): standalone instance(s) of `scheme` with a
    public API. `instances` (name -> dim, default {fi_prefix: dim}) share one
    implementation and one set of tables (named <fi_prefix>_fm_*)."""
    instances = dict(instances or {fi_prefix: dim})
    check_ident("render_integrator", fi_prefix, real, hist_real, *instances)
    for d in instances.values():
        if int(d) != d or d < 1:
            raise ValueError("render_integrator: dim must be a positive integer")
    core = f"{fi_prefix}_fm"
    sets = [TableSet("plain", scheme, False)]
    has_graded = not scheme.classical and scheme.graded is not None
    if has_graded:
        sets.append(TableSet("graded", scheme, True))
    ctx = ApiContext(core=core, real=real, hist=hist_real, has_graded=has_graded, row=scheme.memory_per_state,
                     scheme=scheme, sub_max=scheme.graded.m if has_graded else 1, classical=scheme.classical,
                     instances=tuple(Instance(n, n.upper(), int(d)) for n, d in instances.items()),
                     horizon_steps=int(min(scheme.horizon_steps, UINT32_MAX)))
    header = integrator_doc(core, scheme, hist_real, ", ".join(instances)) + render("fracint_api.h.j2", ctx)
    source = render_core(core, real, hist_real, sets, hist_literal or literal) + render("fracint_api.c.j2", ctx)
    return header, source

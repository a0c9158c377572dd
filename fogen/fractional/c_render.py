"""Render the fixed-memory fractional integrator as C (header, source).

    design_scheme(alpha, h, horizon, tol=1e-9, graded_startup=True) -> FixedMemoryScheme
    render_integrator(scheme, fi_prefix, dim, real, hist_real, literal,
                      emit_constants=True, const_prefix=None, hist_literal=None)
        -> (header_text, source_text)

The header text declares the state struct, the size macros and the six
functions; the source text defines them (and, with emit_constants, the
shared `static const` tables named `<const_prefix>_*`).  The source text
assumes the header text precedes it in the same translation unit and needs
no #include and no libm.  A second instance with the same scheme and a
different dim can reuse the tables: render it with emit_constants=False and
the same const_prefix, after the first one in the same translation unit.

`literal(x)` formats every floating constant; the history tables are of type
`hist_real` and are formatted with `hist_literal` (default: `literal`), so a
float build that keeps a double history should pass a double formatter there.
Output is deterministic: the same inputs give byte-identical text.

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
from typing import Callable

import jinja2

from fogen.fractional.differentiator import MODE_FLUSH, DifferentiatorScheme, design_differentiator
from fogen.fractional.fixed_memory import FixedMemoryScheme, design_scheme
from fogen.core.resources import templates_dir

__all__ = ["design_scheme", "render_integrator", "FixedMemoryScheme", "double_literal",
           "design_differentiator", "render_differentiator", "DifferentiatorScheme"]

_TEMPLATES = templates_dir()
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def double_literal(x: float) -> str:
    """repr-exact C double literal."""
    return "%.17e" % float(x)


def _env() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(_TEMPLATES)),
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,
        autoescape=False,
    )


def _table(values, fmt, per_line: int = 3) -> str:
    vals = [fmt(float(v)) for v in values]
    lines = []
    for i in range(0, len(vals), per_line):
        lines.append("    " + ", ".join(vals[i:i + per_line]) + ",")
    return "\n".join(lines)


def render_integrator(scheme: FixedMemoryScheme, fi_prefix: str, dim: int, real: str,
                      hist_real: str, literal: Callable[[float], str],
                      emit_constants: bool = True, const_prefix: str | None = None,
                      hist_literal: Callable[[float], str] | None = None) -> tuple[str, str]:
    """Render (header_text, source_text) for `scheme` with `dim` components."""
    for name in (fi_prefix, real, hist_real) + ((const_prefix,) if const_prefix else ()):
        if not _IDENT.match(name):
            raise ValueError(f"render_integrator: not a C identifier: {name!r}")
    if int(dim) != dim or dim < 1:
        raise ValueError("render_integrator: dim must be a positive integer")
    hl = hist_literal or literal
    s = scheme
    ctx = dict(
        P=fi_prefix,
        U=fi_prefix.upper(),
        CP=const_prefix or fi_prefix,
        dim=int(dim),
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
        ctx.update(half_h=hl(0.5 * s.h), has_graded=False)
    else:
        g = s.graded
        ctx.update(
            has_graded=g is not None,
            sub_max=g.m if g is not None else 1,
            m_g=g.m if g is not None else 1,
            nb_g=g.nb if g is not None else 1,
            r_g_text=repr(g.r) if g is not None else "1.0",
            h_lit=hl(s.h),
            cw=_table(s.c, hl),
            redge=hl(s.r_edge),
            E=_table(s.E, hl),
            Pm=_table(s.P, hl),
            Qm=_table(s.Q, hl),
            p_fine=_table(s.plain.fine[0], hl),
            p_early=_table([v for row in s.plain.early for v in row], hl),
            p_G=_table([v for row in s.plain.G for v in row], hl),
        )
        if g is not None:
            fine_flat = [v for row in g.fine for v in row]
            ctx.update(
                g_tau=_table(g.tau, hl),
                g_fine=_table(fine_flat, hl),
                g_fine_len=len(fine_flat),
                g_early=_table([v for row in g.early for v in row], hl),
                g_G=_table([v for row in g.G for v in row], hl),
            )
    env = _env()
    header = env.get_template("fracint.h.j2").render(**ctx)
    source = env.get_template("fracint.c.j2").render(**ctx)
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
        ctx.update(bw=_table(s.b, hl), Fm=_table(s.F, hl), Bm=_table(s.B, hl), tiny=hl(MODE_FLUSH))
    env = _env()
    header = env.get_template("fracdiff.h.j2").render(**ctx)
    source = env.get_template("fracdiff.c.j2").render(**ctx)
    return header, source

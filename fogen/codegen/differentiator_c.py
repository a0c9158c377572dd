"""The on-target differentiator of the reference as C: ONE template pair
(templates/ref.{h,c}.j2), instantiated twice.

    ref_context(scheme, hist_literal, alpha_text, h_text) -> RefContext
        the differentiator a controller ships (<name>_ref_*, inside <name>.c/.h:
        fogen.codegen.emit includes the templates with its own names);
    render_differentiator(scheme, prefix, real, hist_real, hist_literal)
        -> (header_text, source_text): the same templates as a translation unit of
        their own (<prefix>_ref, <prefix>_ref_init(ref, r0), <prefix>_ref_step(ref, r)
        -> D^alpha r, <prefix>_ref_beyond_horizon(ref), <prefix>_ref_size(); the types
        <prefix>_real and <prefix>_hist_real; templates/differentiator_unit.{h,c}.j2),
        so the tests (tests/test_fractional_differentiator.py) check what ships.

The tables are of the history type, formatted by `hist_literal`: for a float history,
bit-identity with the float twin (fogen.fractional.differentiator) needs literals that
denote float32(x) exactly (as fogen.codegen.cprinter's float literals do).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from fogen.codegen.integrator_c import UINT32_MAX, c_table, check_ident
from fogen.codegen.signatures import reference_signatures
from fogen.codegen.templates import render
from fogen.fractional.differentiator import MODE_FLUSH, DifferentiatorScheme

__all__ = ["RefContext", "FiniteTest", "ref_context", "finite_test", "render_differentiator"]


@dataclass(frozen=True)
class RefContext:
    """templates/ref.{h,c}.j2: the scheme's sizes and texts, and its tables as C (the literals
    denote the twin's values exactly); inv_h for alpha = 1, else b, F, B and tiny."""

    scheme: DifferentiatorScheme
    classical: bool
    K: int
    M: int
    memory: int
    horizon_steps: int
    alpha_text: str
    h_text: str
    tol_text: str
    valid_text: str
    fit_text: str
    err_text: str
    inv_h: str | None = None
    b: str | None = None
    F: str | None = None
    B: str | None = None
    tiny: str | None = None


@dataclass(frozen=True)
class FiniteTest:
    """templates/finite.c.j2: the IEEE 754 bit pattern test of finiteness (immune to -ffast-math)."""

    bits: str
    mask: str
    size: str


def finite_test(precision: str) -> FiniteTest:
    if precision == "double":
        return FiniteTest("uint64_t", "UINT64_C(0x7FF0000000000000)", "8")
    return FiniteTest("uint32_t", "UINT32_C(0x7F800000)", "4")


def ref_context(s: DifferentiatorScheme, hist_literal: Callable[[float], str], alpha_text: str,
                h_text: str) -> RefContext:
    """The differentiator `s` for templates/ref.{h,c}.j2; alpha_text and h_text name the order
    and the sampling period in its comment (a controller: its alpha and <NAME>_H)."""
    tables = (dict(inv_h=hist_literal(s.b[0])) if s.classical else
              dict(b=c_table(s.b, hist_literal), F=c_table(s.F, hist_literal), B=c_table(s.B, hist_literal),
                   tiny=hist_literal(MODE_FLUSH)))
    return RefContext(scheme=s, classical=s.classical, K=s.K, M=s.M, memory=s.memory_per_state,
                      horizon_steps=int(min(s.horizon_steps, UINT32_MAX)), alpha_text=alpha_text, h_text=h_text,
                      tol_text="%.1e" % s.tol, valid_text="%g" % s.valid_horizon, fit_text="%g" % s.fit_horizon,
                      err_text="%.2e" % s.kernel_rel_err, **tables)


@dataclass(frozen=True)
class DifferentiatorUnit:
    """templates/differentiator_unit.{h,c}.j2 (which include ref.{h,c}.j2): the names a
    controller gives them (prefix, PREFIX, real, sig, proto) plus the C types."""

    prefix: str
    PREFIX: str
    real: str
    real_type: str
    hist_type: str
    ref: RefContext
    finite: FiniteTest
    sig: dict
    proto: dict


def render_differentiator(scheme: DifferentiatorScheme, prefix: str, real: str, hist_real: str,
                          hist_literal: Callable[[float], str]) -> tuple[str, str]:
    """(header_text, source_text) of the shipped differentiator on its own: `real` ("double"
    or "float") is the type of the samples and the output (<prefix>_real), `hist_real` the
    type of the history and the tables (<prefix>_hist_real)."""
    check_ident("render_differentiator", prefix)
    for t in (real, hist_real):
        if t not in ("double", "float"):
            raise ValueError(f"render_differentiator: the types are double or float, got {t!r}")
    sigs = reference_signatures()
    unit = DifferentiatorUnit(
        prefix=prefix, PREFIX=prefix.upper(), real=f"{prefix}_real", real_type=real, hist_type=hist_real,
        ref=ref_context(scheme, hist_literal, repr(scheme.alpha), repr(scheme.h)), finite=finite_test(real),
        sig={s.name: s for s in sigs}, proto={s.name: s.wrapped(prefix, f"{prefix}_real") for s in sigs})
    return render("differentiator_unit.h.j2", unit), render("differentiator_unit.c.j2", unit)

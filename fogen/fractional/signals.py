"""Signals of time given as sympy expressions: float evaluation (unit steps
included) and the derivative between jumps. Shared by the Caputo derivative's
exact and numerical paths and by the simulation's input evaluation."""

from __future__ import annotations

from fractions import Fraction
from typing import Any, Callable

import numpy as np
import sympy as sp

from fogen.core.errors import FogenError
from fogen.core.symbols import TIME

__all__ = ["signal_function", "piecewise_derivative", "as_signal_expr"]


_STEP = sp.Function("fogen_unit_step")


def _np_step(x, h0):
    x = np.asarray(x, dtype=float)
    return np.where(x > 0, 1.0, np.where(x == 0, float(h0), 0.0))


def as_signal_expr(expr: Any) -> sp.Expr:
    if isinstance(expr, str):
        raise TypeError("fogen.fractional.caputo takes sympy expressions, not strings")
    if isinstance(expr, (int, float, Fraction)):
        return sp.Rational(expr.numerator, expr.denominator) if isinstance(expr, Fraction) else sp.sympify(expr)
    if not isinstance(expr, sp.Basic):
        raise TypeError(f"expected a sympy expression, got {type(expr).__name__}")
    bad = expr.free_symbols - {TIME}
    if bad:
        names = ", ".join(sorted(str(s) for s in bad))
        hint = " (use fogen.core.symbols.TIME, the real symbol t)" if any(str(s) == "t" for s in bad) else ""
        raise FogenError(f"a signal may depend on the time t only; it uses {names}{hint}")
    return expr


def signal_function(expr: sp.Expr) -> Callable[[np.ndarray], np.ndarray]:
    """Vectorised float evaluation of an expression in t. Heaviside(s, h0) is h0 at
    s = 0 (unit_step: Heaviside(s, 1) is 1 for s ≥ 0, else 0)."""
    expr = as_signal_expr(expr)
    e = expr.replace(sp.Heaviside, lambda *a: _STEP(a[0], a[1] if len(a) > 1 else sp.S.Half))
    if e.has(sp.DiracDelta):
        raise FogenError(f"cannot evaluate {expr}: it contains a Dirac delta")
    fn = sp.lambdify(TIME, e, modules=[{"fogen_unit_step": _np_step}, "numpy"])

    def f(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        with np.errstate(all="ignore"):
            v = np.asarray(fn(t))
        if np.iscomplexobj(v):
            v = v.real
        return np.broadcast_to(v.astype(float), t.shape).copy()

    return f


def piecewise_derivative(expr: sp.Expr) -> sp.Expr:
    """r' between jumps: the Dirac deltas of the unit steps are dropped."""
    return sp.diff(expr, TIME).replace(sp.DiracDelta, lambda *a: sp.S.Zero)

"""Can the input gain g(x) vanish? (the paper assumes g != 0; u = (...)/g)

Also: |g| below G_MIN, the smallest |g| the emitted step divides by
(fogen.core.precision): an error for a constant g, a warning where a sample
falls below it.

A heuristic, not a proof: g is evaluated at the origin and at fixed
pseudo-random states of [-10, 10]^n; a zero, a sign change between samples,
or an exact real root of a univariate rational g is reported as a witness.
g identically zero is decided exactly (simplify) when every sample is ~0.
It can miss, e.g., a double root with irrational coefficients.
"""

from __future__ import annotations

import math
import random

import sympy as sp

from fogen.core.functions import BY_SYMPY

SAMPLES = 32                 # deterministic sample states
ZERO_TOL = 1e-9              # |g| below this at every sample: ask simplify whether g == 0
MAX_ROOT_DEGREE = 30         # exact real-root search on univariate g up to this degree


def g_findings(g: sp.Expr, xs: tuple[sp.Symbol, ...], g_min: float = 0.0) -> tuple[str | None, str | None]:
    """(an error, a warning) about g, one line each or None.

    Error: g is identically zero, or a constant with |g| < g_min (the emitted
    step refuses to divide by it: it returns ERR_GAIN and holds u on every
    sample). Warning: g can vanish, can fall below g_min at a sampled state, or
    cannot be evaluated anywhere."""
    points = _sample_points(len(xs)) if g.free_symbols else [(0.0,) * len(xs)]
    values = [_float_at(g, dict(zip(xs, point))) for point in points]
    if _identically_zero(g, values):
        return "the input gain g(x) is identically zero; it must be nonzero", None
    if all(v is None for v in values):
        return None, "g cannot be evaluated (not real or not finite) at any sampled state; check its domain"
    if not g.free_symbols and abs(values[0]) < g_min:
        return (f"the input gain g = {values[0]:.3g} is a constant below G_MIN = {g_min:g}: the controller step "
                "refuses to divide by |g| < G_MIN (it returns ERR_GAIN and holds u on every sample)"), None
    witness = _vanishing_witness(g, xs, points, values) if g.free_symbols else None
    if witness is not None:
        return None, f"g can vanish: {witness}; u = (...)/g(x) is undefined there (the paper assumes g != 0)"
    small = next(((pt, v) for pt, v in zip(points, values) if v is not None and abs(v) < g_min), None)
    if small is not None:
        return None, (f"|g| = {abs(small[1]):.3g} < G_MIN = {g_min:g} at {_format_point(xs, small[0])}: "
                      "there the controller step returns ERR_GAIN and holds u")
    return None, None


def _sample_points(n: int) -> list[tuple[float, ...]]:
    """The origin and fixed pseudo-random states in [-10, 10]^n (deterministic)."""
    rng = random.Random(20240101)
    return [(0.0,) * n] + [tuple(rng.uniform(-10, 10) for _ in range(n)) for _ in range(SAMPLES - 1)]


_MATH = {sp.Abs: abs, **{cls: f.numeric for cls, f in BY_SYMPY.items()}}


def _float_at(expr: sp.Expr, values: dict[sp.Symbol, float]) -> float | None:
    """Evaluate a phi/g-grammar expression in floats; None where undefined or not finite."""
    try:
        value = _evaluate(expr, values)
    except (ArithmeticError, ValueError, TypeError, LookupError):
        return None
    return value if math.isfinite(value) else None


def _evaluate(expr: sp.Expr, values: dict[sp.Symbol, float]) -> float:
    if expr.is_Symbol:
        return values[expr]
    if not expr.free_symbols:
        return float(expr)
    args = [_evaluate(arg, values) for arg in expr.args]
    if expr.is_Add:
        return math.fsum(args)
    if expr.is_Mul:
        return math.prod(args)
    if expr.is_Pow:
        return math.pow(*args)
    return _MATH[expr.func](*args)


def _identically_zero(g: sp.Expr, values: list[float | None]) -> bool:
    """Exactly zero after simplification; simplify runs only when g is ~0 at every
    sample that could be evaluated (and at least one could)."""
    if g == 0:
        return True
    finite = [v for v in values if v is not None]
    if not finite or any(abs(v) > ZERO_TOL for v in finite):
        return False
    return sp.simplify(g) == 0


def _vanishing_witness(g: sp.Expr, xs: tuple[sp.Symbol, ...], points: list, values: list) -> str | None:
    """Where g can vanish: a sampled zero, a sign change between samples, or a real
    root of a univariate rational g; None if none is found (not a proof of g != 0)."""
    for point, value in zip(points, values):
        if value == 0:
            return f"g = 0 at {_format_point(xs, point)}"
    positive = next((pt for pt, v in zip(points, values) if v is not None and v > 0), None)
    negative = next((pt for pt, v in zip(points, values) if v is not None and v < 0), None)
    if positive is not None and negative is not None:
        return f"g changes sign between {_format_point(xs, positive)} and {_format_point(xs, negative)}"
    root = _real_root(g)
    return None if root is None else f"g = 0 near {root}"


def _real_root(g: sp.Expr) -> str | None:
    """A real root of g's numerator when g is a rational function of one state with
    rational coefficients and modest degree (exact root isolation), else None."""
    if len(g.free_symbols) != 1:
        return None
    (x,) = g.free_symbols
    if not g.is_rational_function(x) or _degree_bound(g) > MAX_ROOT_DEGREE:
        return None
    numerator = sp.Poly(sp.fraction(sp.cancel(g))[0], x)
    if not (numerator.domain.is_ZZ or numerator.domain.is_QQ):
        return None  # e.g. sqrt(3) in a coefficient: no exact isolation
    intervals = numerator.intervals()
    if not intervals:
        return None
    (low, high), _ = intervals[0]
    return f"{x} = {float((low + high) / 2):.4g}"


def _degree_bound(expr: sp.Expr) -> int:
    """An upper bound on the degrees of numerator and denominator of a rational function
    once brought to one fraction: every part's degree added up."""
    if expr.is_Pow and expr.exp.is_Integer:
        return abs(int(expr.exp)) * _degree_bound(expr.base)
    if expr.is_Symbol:
        return 1
    return sum(_degree_bound(arg) for arg in expr.args)


def _format_point(xs: tuple[sp.Symbol, ...], point: tuple[float, ...]) -> str:
    return ", ".join(f"{x} = {v:.4g}" for x, v in zip(xs, point))

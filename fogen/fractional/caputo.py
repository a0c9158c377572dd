"""The reference r(t) and its Caputo derivative D^α r(t) (from t0 = 0, 0 < α ≤ 1).

α_1 needs D^α r. It is NOT the phase-shifted steady state: for r = sin(ωt),
D^α r = ω t^{1−α} E_{2,2−α}(−ω² t²), which only tends to ω^α sin(ωt + απ/2) as
t → ∞ (docs/method.md#reference-derivative).

Exact path. The terms of ``sp.expand(r)`` are split by linearity. A term that is
(after rewriting sin/cos/sinh/cosh of arguments linear in t as exponentials) a
sum of c·t^k·e^{λt} (k ≥ 0 integer, λ real or complex), or c·t^p (p > 0), or such
a function times unit steps of arguments linear in t, has a closed form:

    D^α t^p              = Γ(p+1)/Γ(p+1−α) t^{p−α}
    D^α e^{λt}           = λ t^{1−α} E_{1,2−α}(λt)
    D^α sin ωt           = ω t^{1−α} E_{2,2−α}(−ω²t²)
    D^α cos ωt           = −ω² t^{2−α} E_{2,3−α}(−ω²t²)
    D^α t^k g  (k ≥ 1)   = Σ_{m=0..k} C(α,m) k!/(k−m)! t^{k−m} D_RL^{α−m} g     (Leibniz, finite)
                           D_RL^β e^{λt} = t^{−β} E_{1,1−β}(λt),
                           D_RL^β sin ωt = ω t^{1−β} E_{2,2−β}(−ω²t²),
                           D_RL^β cos ωt = t^{−β} E_{2,1−β}(−ω²t²)
    D^α [U(t−a) h(t−a)]  = U(t−a) [ (D^α h)(t−a) + h(0) (t−a)^{−α}/Γ(1−α) ]   (t > a)

Purely oscillatory terms (λ = ±iω) use the real E_{2,β} forms above; damped or
growing oscillations use E_{1,β} at complex argument. E_{a,b} is pymittagleffler
(Garrappa's algorithm), replaced by its power series for |z| ≤ 1 (where Garrappa's
algorithm loses up to ~1e-13). Measured against mpmath (E_{2,b}(z) = 1F2(1; b/2,
(b+1)/2; z/4)/Γ(b), E_{1,b}(z) = 1F1(1; b; z)/Γ(b), 30 digits) it stays accurate on
the large negative axis: absolute error ≤ 4e-14 for −1e5 ≤ z ≤ 0 (ω = 2, t = 50 is
z = −1e4), relative ≤ 2e-12 down to −1e7, for b ∈ [0.05, 3]; so no asymptotic
branch is needed. Without pymittagleffler those terms take the numerical path.

Numerical path (every other term): D^α r(t) = (1/Γ(1−α)) [ ∫_0^t (t−s)^{−α} r'(s) ds
+ Σ_{t_j < t} J_j (t − t_j)^{−α} ], r' taken piecewise between unit-step jumps t_j
of size J_j. r' is resolved on adaptive panels (16-point Gauss–Legendre, Legendre
tail test) whose size is chosen so that the interpolation error, integrated
against the kernel, stays below 0.1·tol on [0, T]. For every t: panels far from
t's panel are summed once per panel at 20 Chebyshev points in t and interpolated
(the kernel is analytic there), nearby panels by Gauss–Legendre, and the panels
touching t by Gauss–Jacobi product integration (weight (t−s)^{−α}) of the Legendre
interpolant. The error estimate is checked against tol; a signal that cannot be
resolved to tol is an error, never a silent loss of accuracy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
import sympy as sp

from fogen.core.errors import FogenError
from fogen.core.symbols import TIME
from fogen.fractional.caputo_exact import _HAVE_ML, _ExpPolyCaputo, _exp_poly, _shifted_terms, mittag_leffler
from fogen.fractional.caputo_numerical import _NumericalCaputo
from fogen.fractional.signals import as_signal_expr, piecewise_derivative, signal_function

__all__ = ["ReferenceSignal", "reference_signal", "signal_function", "mittag_leffler"]


@dataclass
class _Plan:
    exact: list[tuple[float | None, float, _ExpPolyCaputo]]   # (shift a or None, h(0), D^α of h)
    residual: sp.Expr                                          # terms left to the numerical path


def _plan(expr: sp.Expr, force_numerical: bool) -> _Plan:
    if force_numerical:
        return _Plan([], expr)
    residual = sp.S.Zero
    groups: dict[sp.Expr | None, dict] = {}
    for term in sp.Add.make_args(sp.expand(expr)):
        if not term.has(TIME):
            continue
        parts = _shifted_terms(term)
        decomposed = []
        if parts is not None:
            for a, g in parts:
                h = g if a is None else g.subs(TIME, TIME + a)
                terms = _exp_poly(h)
                if terms is not None and not _HAVE_ML and any(lam != 0 for _, lam in terms):
                    terms = None
                if terms is None:
                    decomposed = None
                    break
                decomposed.append((a, terms))
        if parts is None or decomposed is None:
            residual += term
            continue
        for a, terms in decomposed:
            acc = groups.setdefault(a, {})
            for key, c in terms.items():
                acc[key] = acc.get(key, sp.S.Zero) + c
    exact = []
    for a, terms in groups.items():
        terms = {k: c for k, c in ((k, sp.expand(c)) for k, c in terms.items()) if c != 0}
        if not terms:
            continue
        unit = _ExpPolyCaputo(terms)
        exact.append((None if a is None else float(a), unit.at_zero if a is not None else 0.0, unit))
    return _Plan(exact, residual)


def _as_alpha(alpha: Any) -> sp.Rational:
    if isinstance(alpha, str):
        raise TypeError("alpha must be a number, not a string")
    if isinstance(alpha, sp.Basic):
        if alpha.is_Rational:
            a = sp.Rational(alpha)
        elif alpha.is_number and alpha.is_real:
            f = Fraction(float(alpha)).limit_denominator(10**9)
            a = sp.Rational(f.numerator, f.denominator)
        else:
            raise FogenError(f"alpha must be a number, got {alpha}")
    elif isinstance(alpha, (int, Fraction)):
        a = sp.Rational(alpha)
    else:
        f = Fraction(float(alpha)).limit_denominator(10**9)
        a = sp.Rational(f.numerator, f.denominator)
    if not (0 < a <= 1):
        raise FogenError(f"the fractional order alpha must satisfy 0 < alpha <= 1, got {a}")
    return a


@dataclass(frozen=True)
class ReferenceSignal:
    """r(t) and D^α r(t). ``method`` is "exact" (closed form; ``tolerance`` 0.0, up to
    float rounding of the special functions) or "numerical" (some term needs quadrature;
    ``tolerance`` is the absolute accuracy of D^α r the quadrature guarantees, checked
    by its error estimate on [0, max t])."""

    expr: sp.Expr
    alpha: sp.Rational
    method: str
    tolerance: float
    _plan: _Plan | None = field(default=None, repr=False, compare=False)
    _engine: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "expr", as_signal_expr(self.expr))
        object.__setattr__(self, "alpha", _as_alpha(self.alpha))
        if self.method not in ("exact", "numerical"):
            raise ValueError(f"method must be 'exact' or 'numerical', got {self.method!r}")
        plan = self._plan
        if plan is None:
            plan = _plan(self.expr, force_numerical=self.method == "numerical")
            object.__setattr__(self, "_plan", plan)
        if self.alpha != 1 and plan.residual != 0 and self.method == "exact":
            raise FogenError(f"D^alpha of {plan.residual} has no closed form here; use method='numerical'")
        eng = self._engine
        eng["value"] = signal_function(self.expr)
        if self.alpha == 1:
            eng["derivative"] = signal_function(piecewise_derivative(self.expr))
        elif plan.residual != 0:
            if not self.tolerance > 0:
                raise ValueError("the numerical path needs a tolerance > 0")
            eng["numerical"] = _NumericalCaputo(plan.residual, float(self.alpha), float(self.tolerance))

    def value(self, t: np.ndarray) -> np.ndarray:
        """r(t), vectorised."""
        return self._engine["value"](t)

    def caputo(self, t: np.ndarray) -> np.ndarray:
        """D^α r(t) (Caputo, from 0), vectorised, t ≥ 0."""
        return self.caputo_with_error(t)[0]

    def caputo_with_error(self, t: np.ndarray) -> tuple[np.ndarray, float]:
        """(D^α r(t), estimated absolute error bound on [0, max t]); the bound is 0.0 on the exact path."""
        t = np.asarray(t, dtype=float)
        shape = t.shape
        t = t.ravel()
        if t.size and not np.all(t >= 0):
            raise ValueError("D^alpha r(t) is defined for t >= 0 only (Caputo derivative from t0 = 0)")
        if self.alpha == 1:
            return self._engine["derivative"](t).reshape(shape), 0.0
        a = float(self.alpha)
        out = np.zeros_like(t)
        for shift, h0, unit in self._plan.exact:
            if shift is None:
                out += unit(t, a)
            else:
                after = t > shift
                tau = t[after] - shift
                out[after] += unit(tau, a) + h0 * np.power(tau, -a) / math.gamma(1 - a)
        estimate = 0.0
        if "numerical" in self._engine:
            v, estimate = self._engine["numerical"](t)
            out += v
        return out.reshape(shape), estimate


def reference_signal(expr: sp.Expr, alpha, tol: float = 1e-10, *, _force_numerical: bool = False) -> ReferenceSignal:
    """r(t) = expr (a sympy expression in fogen.core.symbols.TIME) and its Caputo derivative of
    order alpha from 0: exact where every term has a closed form, else numerical to the
    absolute tolerance tol."""
    expr = as_signal_expr(expr)
    a = _as_alpha(alpha)
    if a == 1:
        return ReferenceSignal(expr, a, "exact", 0.0, _Plan([], sp.S.Zero))
    plan = _plan(expr, force_numerical=_force_numerical)
    if plan.residual == 0:
        return ReferenceSignal(expr, a, "exact", 0.0, plan)
    if not tol > 0:
        raise ValueError("tol must be > 0")
    return ReferenceSignal(expr, a, "numerical", float(tol), plan)

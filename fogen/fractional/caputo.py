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
from typing import Any, Callable

import numpy as np
import sympy as sp
from scipy import special

from fogen.core.errors import FogenError
from fogen.core.symbols import TIME

__all__ = ["ReferenceSignal", "reference_signal", "signal_function", "mittag_leffler"]


# --------------------------------------------------------------------------- evaluation of expressions

_STEP = sp.Function("fogen_unit_step")


def _np_step(x, h0):
    x = np.asarray(x, dtype=float)
    return np.where(x > 0, 1.0, np.where(x == 0, float(h0), 0.0))


def _as_expr(expr: Any) -> sp.Expr:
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
    expr = _as_expr(expr)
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


def _piecewise_derivative(expr: sp.Expr) -> sp.Expr:
    """r' between jumps: the Dirac deltas of the unit steps are dropped."""
    return sp.diff(expr, TIME).replace(sp.DiracDelta, lambda *a: sp.S.Zero)


# --------------------------------------------------------------------------- Mittag-Leffler

_SERIES_TERMS = 36          # |z| ≤ 1: last term ≤ 1/Γ(36) ≈ 1e-40


try:
    import pymittagleffler as _pymittagleffler  # noqa: F401
    _HAVE_ML = True
except ImportError:                 # closed forms that need E_{a,b} then go to the numerical path
    _HAVE_ML = False


def mittag_leffler(z, a: float, b: float) -> np.ndarray:
    """E_{a,b}(z) = Σ z^k / Γ(ak + b), vectorised (a ∈ {1, 2} here, b > 0).
    Power series for |z| ≤ 1, pymittagleffler (Garrappa 2015) elsewhere."""
    z = np.asarray(z)
    complex_in = np.iscomplexobj(z)
    zc = z.astype(complex).ravel()
    out = np.empty_like(zc)
    small = np.abs(zc) <= 1.0
    if small.any():
        zs = zc[small]
        acc = np.full_like(zs, special.rgamma(a * _SERIES_TERMS + b))
        for k in range(_SERIES_TERMS - 1, -1, -1):
            acc = acc * zs + special.rgamma(a * k + b)
        out[small] = acc
    big = ~small
    if big.any():
        out[big] = np.asarray(_pymittagleffler.mittag_leffler(zc[big], float(a), float(b)), dtype=complex)
    out = out.reshape(z.shape)
    return out if complex_in else out.real


# --------------------------------------------------------------------------- exact closed forms

def _linear(arg: sp.Expr) -> tuple[sp.Expr, sp.Expr] | None:
    """arg = p t + q with numbers p, q: (p, q), else None."""
    if not arg.has(TIME):
        return None
    p = sp.diff(arg, TIME)
    if p.has(TIME):
        return None
    q = sp.expand(arg - p * TIME)
    if q.has(TIME) or not (p.is_number and q.is_number):
        return None
    return p, q


_OSC = (sp.sin, sp.cos, sp.sinh, sp.cosh)


def _exp_poly(g: sp.Expr) -> dict[tuple[sp.Expr, sp.Expr], sp.Expr] | None:
    """g as Σ c t^k e^{λt}: {(k, λ): c}, or None. k is a non-negative integer, or a
    positive number with λ = 0 (a pure power)."""
    g = g.replace(lambda e: isinstance(e, _OSC) and _linear(e.args[0]) is not None,
                  lambda e: e.rewrite(sp.exp))
    g = sp.expand(g)
    terms: dict[tuple[sp.Expr, sp.Expr], sp.Expr] = {}
    for term in sp.Add.make_args(g):
        c, k, lam = sp.S.One, sp.S.Zero, sp.S.Zero
        for f in sp.Mul.make_args(term):
            if not f.has(TIME):
                c *= f
            elif f == TIME:
                k += 1
            elif f.is_Pow and f.base == TIME and f.exp.is_number and f.exp.is_real:
                k += f.exp
            elif isinstance(f, sp.exp) and (lin := _linear(f.args[0])) is not None:
                lam += lin[0]
                c *= sp.exp(lin[1])
            elif (f.is_Pow and not f.base.has(TIME) and f.base.is_positive
                  and (lin := _linear(f.exp)) is not None):                   # b^(p t + q)
                lam += lin[0] * sp.log(f.base)
                c *= f.base ** lin[1]
            else:
                return None
        k = sp.nsimplify(k) if k.is_Float else k
        if not c.is_number or (k != 0 and not k.is_positive):
            return None
        if not k.is_integer and lam != 0:
            return None
        key = (k, sp.expand(lam))
        terms[key] = terms.get(key, sp.S.Zero) + c
    return {key: c for key, c in terms.items() if c != 0}


def _binom(alpha: float, m: int) -> float:
    return float(special.binom(alpha, m))


def _pow(t: np.ndarray, e: float) -> np.ndarray:
    """t^e with 0^e = 0 for e > 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(t > 0, np.power(np.where(t > 0, t, 1.0), e), 0.0 if e > 0 else (1.0 if e == 0 else np.inf))


def _d_tk_osc(t: np.ndarray, k: int, w: float, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """(D^α t^k cos ωt, D^α t^k sin ωt), real, ω > 0."""
    z = -(w * t) ** 2
    if k == 0:
        dc = -w * w * _pow(t, 2 - alpha) * mittag_leffler(z, 2, 3 - alpha)
        ds = w * _pow(t, 1 - alpha) * mittag_leffler(z, 2, 2 - alpha)
        return dc, ds
    dc = np.zeros_like(t)
    ds = np.zeros_like(t)
    for m in range(k + 1):
        f = _binom(alpha, m) * math.factorial(k) / math.factorial(k - m)
        dc = dc + f * mittag_leffler(z, 2, 1 + m - alpha)
        ds = ds + f * mittag_leffler(z, 2, 2 + m - alpha)
    return _pow(t, k - alpha) * dc, w * _pow(t, k + 1 - alpha) * ds


def _d_tk_exp(t: np.ndarray, k: int, lam: complex, alpha: float) -> np.ndarray:
    """D^α t^k e^{λt} (λ ≠ 0 real or complex)."""
    z = lam * t if np.iscomplexobj(lam) or isinstance(lam, complex) else float(lam) * t
    if k == 0:
        return lam * _pow(t, 1 - alpha) * mittag_leffler(z, 1, 2 - alpha)
    acc = 0.0
    for m in range(k + 1):
        acc = acc + _binom(alpha, m) * math.factorial(k) / math.factorial(k - m) * mittag_leffler(z, 1, 1 + m - alpha)
    return _pow(t, k - alpha) * acc


class _ExpPolyCaputo:
    """D^α of Σ c t^k e^{λt} (from _exp_poly), evaluated in floating point."""

    def __init__(self, terms: dict[tuple[sp.Expr, sp.Expr], sp.Expr]):
        self.units: list[tuple] = []
        self.at_zero = complex(sp.N(sum((c for (k, _), c in terms.items() if k == 0), sp.S.Zero), 30)).real  # h(0)
        seen = set()
        for (k, lam), c in terms.items():
            if (k, lam) in seen:
                continue
            seen.add((k, lam))
            cc = complex(sp.N(c, 30))
            lam_c = complex(sp.N(lam, 30))
            if lam == 0:
                if k != 0:
                    self.units.append(("power", cc.real, float(k)))
                continue
            if lam_c.imag == 0:
                self.units.append(("exp", cc.real, int(k), lam_c.real))
                continue
            conj_key = (k, sp.expand(sp.conjugate(lam)))
            dc = complex(sp.N(terms.get(conj_key, 0), 30))
            seen.add(conj_key)
            if lam_c.imag < 0:                       # keep ω > 0 for the unit; swap roles
                cc, dc, lam_c = dc, cc, lam_c.conjugate()
            # c e^{λt} + d e^{λ̄t} → c X + d X̄ with X = D^α t^k e^{λt} (t real)
            self.units.append(("osc" if lam_c.real == 0 else "cexp", cc, dc, int(k), lam_c))

    def __call__(self, t: np.ndarray, alpha: float) -> np.ndarray:
        out = np.zeros_like(t)
        for u in self.units:
            kind = u[0]
            if kind == "power":
                _, c, p = u
                out += c * math.gamma(p + 1) / math.gamma(p + 1 - alpha) * _pow(t, p - alpha)
            elif kind == "exp":
                _, c, k, lam = u
                out += c * _d_tk_exp(t, k, lam, alpha)
            else:
                _, c, d, k, lam = u
                if kind == "osc":
                    dcos, dsin = _d_tk_osc(t, k, lam.imag, alpha)
                    X = dcos + 1j * dsin
                else:
                    X = _d_tk_exp(t, k, lam, alpha)
                out += (c * X + d * np.conj(X)).real
        return out


def _step_factor(f: sp.Expr) -> tuple[int, sp.Expr] | None | bool:
    """A unit-step factor H(p t + q, h0)**n: (+1, a) for U(t − a), (−1, a) for
    1 − U(t − a) (equal a.e.); False if f is not a step; None if unsupported."""
    base = f.base if f.is_Pow and f.exp.is_Integer and f.exp > 0 else f
    if not isinstance(base, sp.Heaviside):
        return False
    lin = _linear(base.args[0])
    if lin is None or lin[0] == 0:
        return None
    p, q = lin
    a = -q / p
    if not a.is_real:
        return None
    if p.is_positive:
        return 1, a
    if a.is_nonpositive:             # H(q - |p| t) with a ≤ 0: a jump at t = 0 itself (or none): numerical
        return None
    return -1, a


def _shifted_terms(term: sp.Expr) -> list[tuple[sp.Expr | None, sp.Expr]] | None:
    """term = c Π H_i · g(t) → [(a or None, ±g), …] meaning Σ ±U(t − a) g(t); None if unsupported."""
    steps, rest = [], sp.S.One
    for f in sp.Mul.make_args(term):
        s = _step_factor(f)
        if s is None:
            return None
        if s is False:
            if f.has(sp.Heaviside):
                return None
            rest *= f
        else:
            steps.append(s)
    combos: list[tuple[int, sp.Expr | None]] = [(1, None)]     # (sign, shift) with shift None = no step
    for sign, a in steps:
        new = []
        for s0, a0 in combos:
            both = a if a0 is None else sp.Max(a0, a)
            if sign == 1:
                new.append((s0, both))
            else:
                new.append((s0, a0))
                new.append((-s0, both))
        combos = new
    out = []
    for s0, a0 in combos:
        if a0 is not None and a0.is_nonpositive:
            a0 = None                       # U(t − a) = 1 on t ≥ 0
        out.append((a0, s0 * rest))
    return out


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


# --------------------------------------------------------------------------- numerical path

_N = 16                      # Gauss–Legendre nodes per panel
_M_CHEB = 20                 # Chebyshev points per panel for the far field in t
_M_GJ = 10                   # Gauss–Jacobi nodes (exact for the degree-15 interpolant)
_MAX_PANELS = 200_000
_XG, _WG = np.polynomial.legendre.leggauss(_N)
_LEG_FROM_NODES = (np.polynomial.legendre.legvander(_XG, _N - 1) * _WG[:, None]
                   * ((2 * np.arange(_N) + 1) / 2)[None, :])          # c = F @ this
_KC = np.arange(_M_CHEB)
_XC = np.cos((2 * _KC + 1) * np.pi / (2 * _M_CHEB))                  # Chebyshev points, 1st kind
_WC = (-1.0) ** _KC * np.sin((2 * _KC + 1) * np.pi / (2 * _M_CHEB))   # their barycentric weights


def _legendre_eval(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Σ_k c[:, k] P_k(x), c (K, n), x (K, m) → (K, m). Forward recurrence: stable, also for
    the mild extrapolation |x| ≤ 3 the near-field subtraction needs (the Legendre coefficients of
    a resolved r' decay, so their rounding is not amplified the way a Lagrange form would be)."""
    p0 = np.ones_like(x)
    p1 = x
    acc = c[:, :1] * p0 + c[:, 1:2] * p1
    for k in range(1, c.shape[1] - 1):
        p0, p1 = p1, ((2 * k + 1) * x * p1 - k * p0) / (k + 1)
        acc += c[:, k + 1:k + 2] * p1
    return acc


def _step_roots(expr: sp.Expr) -> list[sp.Expr]:
    roots = set()
    for h in expr.atoms(sp.Heaviside):
        arg = h.args[0]
        if not arg.has(TIME):
            continue
        sol = sp.solveset(arg, TIME, sp.Interval(0, sp.oo))
        if not isinstance(sol, sp.FiniteSet):
            raise FogenError(f"unit step {h}: its argument must cross zero at finitely many times t >= 0")
        roots.update(sol)
    return sorted(roots, key=lambda r: float(r))


def _jumps(expr: sp.Expr) -> list[tuple[float, float]]:
    """[(t_j, J_j)]: r jumps by J_j at t_j ≥ 0 (at t_j = 0: J = r(0+) − r(0))."""
    out = []
    steps = list(expr.atoms(sp.Heaviside))
    for root in _step_roots(expr):
        left, right = {}, {}
        for h in steps:
            arg = h.args[0]
            if sp.simplify(arg.subs(TIME, root)) != 0:
                continue
            d, m = arg, 0
            while True:
                d = sp.diff(d, TIME)
                m += 1
                val = sp.N(d.subs(TIME, root), 30)
                if val != 0 or m > 8:
                    break
            if val == 0:
                raise FogenError(f"unit step {h}: cannot tell the side of its jump at t = {root}")
            s_right = 1 if val > 0 else -1
            s_left = s_right * (-1) ** m
            right[h] = 1 if s_right > 0 else 0
            left[h] = 1 if s_left > 0 else 0
        if not right:
            continue
        if root == 0:
            left = {h: h.subs(TIME, 0) for h in right}      # the value at t = 0 itself
        r_right = expr.subs(right).subs(TIME, root)
        r_left = expr.subs(left).subs(TIME, root)
        J = float(sp.N(sp.re(r_right - r_left), 30))
        if J != 0:
            out.append((float(root), J))
    return out


class _Panels:
    """r' resolved on [0, T] and everything the evaluation reuses."""

    def __init__(self, f: Callable, alpha: float, tol: float, T: float, breaks: list[float]):
        self.T = T
        a = alpha
        g2a = math.gamma(2 - a)
        eps_panel = 0.1 * tol * g2a / T ** (1 - a)
        negligible = 1e-3 * tol          # a panel whose whole worst-case contribution is below this
        w_min = 1e-13 * max(T, 1.0)
        pts = sorted({0.0, T, *[b for b in breaks if 0 < b < T]})
        queue = []
        for lo, hi in zip(pts[:-1], pts[1:]):
            e = np.linspace(lo, hi, 5)
            queue += list(zip(e[:-1], e[1:]))
        A, B, F, C = [], [], [], []
        self.estimate = 0.0
        worst_regular = 0.0
        while queue:
            lo = np.array([q[0] for q in queue])
            hi = np.array([q[1] for q in queue])
            S = (lo + hi)[:, None] / 2 + (hi - lo)[:, None] / 2 * _XG[None, :]
            Fq = f(S)
            if not np.all(np.isfinite(Fq)):
                bad = S[~np.isfinite(Fq)][0]
                raise FogenError(f"D^alpha r: r'(t) is not finite at t = {bad:.6g}")
            Cq = Fq @ _LEG_FROM_NODES
            err = np.abs(Cq[:, -3:]).sum(axis=1)
            noise = 1e-14 * np.abs(Fq).max(axis=1) * _N
            W = hi - lo
            ok_regular = err <= max(eps_panel, 0.0)
            ok_small = err * W ** (1 - a) / g2a <= negligible
            ok_floor = (err <= noise) | (W <= w_min)
            ok = ok_regular | ok_small | ok_floor
            for i in np.nonzero(ok)[0]:
                A.append(lo[i]); B.append(hi[i]); F.append(Fq[i]); C.append(Cq[i])
                if ok_regular[i] or ok_floor[i]:
                    worst_regular = max(worst_regular, err[i])
                else:
                    self.estimate += err[i] * W[i] ** (1 - a) / g2a
            queue = []
            for i in np.nonzero(~ok)[0]:
                mid = (lo[i] + hi[i]) / 2
                queue += [(lo[i], mid), (mid, hi[i])]
            if len(A) + len(queue) > _MAX_PANELS:
                raise FogenError("D^alpha r: r'(t) needs more than "
                                 f"{_MAX_PANELS} quadrature panels on [0, {T:g}]; cannot reach tolerance {tol:g}")
        order = np.argsort(A)
        self.A = np.array(A)[order]
        self.B = np.array(B)[order]
        self.W = self.B - self.A
        self.F = np.array(F)[order]
        self.C = np.array(C)[order]
        self.S = (self.A + self.B)[:, None] / 2 + self.W[:, None] / 2 * _XG[None, :]
        self.WF = (self.W[:, None] / 2 * _WG[None, :]) * self.F
        self.estimate += worst_regular * T ** (1 - a) / g2a
        # rounding: sums of |terms| of size max|r'| ∫ kernel
        self.estimate += 2e-15 * np.abs(self.F).max() * T ** (1 - a) / g2a
        self.alpha = a
        # far field of each panel j: panels p < q_j (B_p ≤ A_j − W_j), at Chebyshev points of panel j
        self.q = np.searchsorted(self.B, self.A - self.W, side="right")
        P = len(self.A)
        self.X = (self.A + self.B)[:, None] / 2 + self.W[:, None] / 2 * _XC[None, :]
        self.Phi = np.zeros((P, _M_CHEB))
        Sf, WFf = self.S.ravel(), self.WF.ravel()
        rows = max(1, 4_000_000 // (_M_CHEB * max(int(self.q.max()) * _N, 1)))
        for j in range(0, P, rows):
            j1 = min(P, j + rows)
            L = int(self.q[j:j1].max()) * _N
            if L:
                d = self.X[j:j1, :, None] - Sf[None, None, :L]
                lim = (self.q[j:j1] * _N)[:, None, None]
                d = np.where(np.arange(L)[None, None, :] < lim, d, np.inf)
                self.Phi[j:j1] = np.power(d, -a) @ WFf[:L]
        self.xj, self.wj = special.roots_jacobi(_M_GJ, -a, 0.0)

    def _gj(self, p: np.ndarray, start: np.ndarray, t: np.ndarray) -> np.ndarray:
        """∫_start^t (t−s)^{−α} P(s) ds by Gauss–Jacobi (exact for P), P the Legendre interpolant
        of r' on panel p (evaluated beyond the panel's right end when t > B_p)."""
        lo, hi = self.A[p], self.B[p]
        h = (t - start) / 2
        s = start[:, None] + h[:, None] * (1 + self.xj[None, :])
        x = (2 * s - (lo + hi)[:, None]) / (hi - lo)[:, None]
        return np.power(h, 1 - self.alpha) * (_legendre_eval(self.C[p], x) @ self.wj)

    def integral(self, t: np.ndarray) -> np.ndarray:
        """∫_0^t (t−s)^{−α} r'(s) ds for 0 ≤ t ≤ T (t 1-D)."""
        a = self.alpha
        N = len(t)
        j = np.clip(np.searchsorted(self.B, t, side="left"), 0, len(self.B) - 1)
        A, B, W = self.A[j], self.B[j], self.W[j]
        # far field (panels p < q_j): barycentric interpolation of Phi[j] at t
        x = (2 * t - A - B) / W
        diff = x[:, None] - _XC[None, :]
        hit = diff == 0
        r = _WC[None, :] / np.where(hit, 1.0, diff)
        out = (r * self.Phi[j]).sum(axis=1) / r.sum(axis=1)
        if hit.any():
            rows, cols = np.nonzero(hit)
            out[rows] = self.Phi[j[rows], cols]
        # product-integration tasks (panel, start, t, sign, row): own panel [A_j, t], near panels
        inside = np.nonzero(t > A)[0]
        tasks = [(j[inside], A[inside], t[inside], np.ones(len(inside)), inside)]
        # intermediate panels q_j ≤ p < j: Gauss–Legendre when t − B_p ≥ W_p/2, else near
        counts = j - self.q[j]
        tot = int(counts.sum())
        if tot:
            it = np.repeat(np.arange(N), counts)
            first = np.repeat(np.cumsum(counts) - counts, counts)
            p = self.q[j][it] + (np.arange(tot) - first)
            tt = t[it]
            direct = tt - self.B[p] >= self.W[p] / 2
            if direct.any():
                pd, td = p[direct], tt[direct]
                v = (np.power(td[:, None] - self.S[pd], -a) * self.WF[pd]).sum(axis=1)
                out += np.bincount(it[direct], weights=v, minlength=N)
            near = ~direct
            if near.any():
                pn, tn, itn = p[near], tt[near], it[near]
                one = np.ones(len(pn))
                tasks += [(pn, self.A[pn], tn, one, itn), (pn, self.B[pn], tn, -one, itn)]
        pp, st, tk, sg, row = (np.concatenate(v) for v in zip(*tasks))
        if len(pp):
            out += np.bincount(row, weights=sg * self._gj(pp, st, tk), minlength=N)
        out[t <= 0] = 0.0
        return out


class _NumericalCaputo:
    def __init__(self, expr: sp.Expr, alpha: float, tol: float):
        self.alpha = alpha
        self.tol = tol
        self.f = signal_function(_piecewise_derivative(expr))
        self.jumps = _jumps(expr)
        self.panels: _Panels | None = None

    def _panels_for(self, T: float) -> _Panels:
        if self.panels is None or self.panels.T < T:
            grow = 2 * self.panels.T if self.panels is not None else 0.0
            Tb = max(T, grow)
            panels = _Panels(self.f, self.alpha, self.tol, Tb, [tj for tj, _ in self.jumps])
            if panels.estimate > self.tol:
                raise FogenError(f"D^alpha r on [0, {Tb:g}]: estimated quadrature error {panels.estimate:.2g} "
                                 f"exceeds the tolerance {self.tol:g}; r'(t) is too rough or too large for it")
            self.panels = panels
        return self.panels

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, float]:
        a = self.alpha
        out = np.zeros_like(t)
        T = float(t.max()) if t.size else 0.0
        estimate = 0.0
        if T > 0:
            panels = self._panels_for(T)
            estimate = panels.estimate
            for i in range(0, t.size, 20000):
                out[i:i + 20000] = panels.integral(t[i:i + 20000])
        for tj, J in self.jumps:
            after = t > tj
            out[after] += J * np.power(t[after] - tj, -a)
        return out / math.gamma(1 - a), estimate


# --------------------------------------------------------------------------- public API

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
        object.__setattr__(self, "expr", _as_expr(self.expr))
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
            eng["derivative"] = signal_function(_piecewise_derivative(self.expr))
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
    expr = _as_expr(expr)
    a = _as_alpha(alpha)
    if a == 1:
        return ReferenceSignal(expr, a, "exact", 0.0, _Plan([], sp.S.Zero))
    plan = _plan(expr, force_numerical=_force_numerical)
    if plan.residual == 0:
        return ReferenceSignal(expr, a, "exact", 0.0, plan)
    if not tol > 0:
        raise ValueError("tol must be > 0")
    return ReferenceSignal(expr, a, "numerical", float(tol), plan)

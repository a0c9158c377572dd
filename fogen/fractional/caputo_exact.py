"""Closed-form Caputo derivatives (from t0 = 0) of exponential polynomials and
unit-step-shifted terms, and the Mittag-Leffler function E_{a,b} they use.
The formulas are listed in fogen/fractional/caputo.py; this module evaluates them.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from fogen.core.symbols import TIME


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
        from scipy import special          # here, not at import: scipy.special costs a warm run 0.3 s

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
    from scipy import special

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

"""Numerical Caputo derivative of a signal with no closed form: adaptive
Gauss-Legendre panels for r', Chebyshev far field, Gauss-Jacobi product
integration near t, jumps of unit steps added exactly; a stated tolerance that
is checked, never silently lost (see fogen/fractional/caputo.py).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import sympy as sp

from fogen.core.errors import FogenError
from fogen.core.symbols import TIME
from fogen.fractional.signals import piecewise_derivative, signal_function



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
        from scipy import special          # here: scipy.special costs every warm run 0.3 s at import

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
        self.f = signal_function(piecewise_derivative(expr))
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

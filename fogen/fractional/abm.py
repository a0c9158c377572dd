"""Diethelm-Ford-Freed fractional Adams-Bashforth-Moulton PECE (full memory),
uniform grid t_n = n h from t = 0:

    y^P_{n+1} = y0 + h^a/Gamma(a+1) sum_{j=0}^{n} b_{n-j} f_j,     b_k = (k+1)^a - k^a
    y_{n+1}   = y0 + h^a/Gamma(a+2) (f(t_{n+1}, y^P) + sum_{j=0}^{n} a_{j,n+1} f_j)

(product rectangle predictor, product trapezoidal corrector).  The weights
are computed without cancellation and the history sums by the online fast
convolution of product_integration.py (O(N log^2 N), O(N) memory).
"""

from __future__ import annotations

import math

import numpy as np

from fogen.fractional.product_integration import RHS, online_convolution, uniform_weights


def rectangle_weights(alpha: float, h: float, n: int) -> np.ndarray:
    """w[d] = h^a/Gamma(a+1) (d^a - (d-1)^a) for d = 1..n, w[0] = 0."""
    d = np.arange(n + 1, dtype=float)
    w = np.zeros(n + 1)
    w[1] = 1.0
    dd = d[2:]
    w[2:] = dd ** alpha * (-np.expm1(alpha * np.log1p(-1.0 / dd)))
    return w * h ** alpha / math.gamma(alpha + 1.0)


def solve_abm(alpha: float, f: RHS, y0, h: float, n_steps: int):
    """Returns (t, y), y of shape (n_steps + 1, dim)."""
    y0 = np.atleast_1d(np.asarray(y0, dtype=float))
    dim = y0.size
    t = h * np.arange(n_steps + 1, dtype=float)
    Y = np.empty((n_steps + 1, dim))
    Y[0] = y0
    if alpha == 1.0:
        fl = f(0.0, y0)
        for n in range(n_steps):
            yp = Y[n] + h * fl
            Y[n + 1] = Y[n] + 0.5 * h * (fl + f(t[n + 1], yp))
            fl = f(t[n + 1], Y[n + 1])
        return t, Y
    c, R = uniform_weights(alpha, h, n_steps)
    b = rectangle_weights(alpha, h, n_steps)
    corr0 = R - c                   # node 0 carries only the right half of its hat
    f0 = np.asarray(f(0.0, y0), dtype=float)

    def step(u, accs):
        if u == 0:
            return f0
        yp = y0 + accs[0]
        C = y0 + accs[1] + corr0[u] * f0
        Y[u] = C + c[0] * f(t[u], yp)
        return np.asarray(f(t[u], Y[u]), dtype=float)

    online_convolution(n_steps + 1, dim, [b, c], step)
    return t, Y

"""Grunwald-Letnikov scheme with the short-memory principle (baseline).

    h^-a sum_{j=0}^{n} g_j (y_{n-j} - y0) = f(t_n, y_n),   g_j = (-1)^j binom(a, j),

with the sum cut to j <= L (memory: the last L values of y per state),
solved as P(EC): y^P from f(t_n, y_{n-1}), then one correction.
First order in h; the truncated memory adds an error that grows with t.
"""

from __future__ import annotations

import numpy as np

from fogen.fractional.product_integration import RHS


def gl_coefficients(alpha: float, n: int) -> np.ndarray:
    g = np.empty(n + 1)
    g[0] = 1.0
    for j in range(1, n + 1):
        g[j] = g[j - 1] * (1.0 - (alpha + 1.0) / j)
    return g


def solve_gl(alpha: float, f: RHS, y0, h: float, n_steps: int, memory: int | None = None):
    """Returns (t, y).  memory = L (None: full memory)."""
    y0 = np.atleast_1d(np.asarray(y0, dtype=float))
    dim = y0.size
    L = n_steps if memory is None else int(memory)
    g = gl_coefficients(alpha, L)
    grev = g[1:][::-1].copy()           # grev[-j] = g_j
    t = h * np.arange(n_steps + 1, dtype=float)
    Y = np.empty((n_steps + 1, dim))
    Y[0] = y0
    D = np.zeros((n_steps + 1, dim))    # y - y0 (only the last L rows are read)
    ha = h ** alpha
    for n in range(1, n_steps + 1):
        j0 = max(0, n - L)
        base = y0 - grev[L - (n - j0):] @ D[j0:n]
        yp = base + ha * f(t[n], Y[n - 1])
        Y[n] = base + ha * f(t[n], yp)
        D[n] = Y[n] - y0
    return t, Y

"""Grunwald-Letnikov scheme with the short-memory principle (baseline).

    h^-a sum_{j=0}^{n} g_j (y_{n-j} - y0) = f(t_n, y_n),   g_j = (-1)^j binom(a, j),

with the sum cut to j <= L (memory: the last L values of y per state),
solved as P(EC): y^P from f(t_n, y_{n-1}), then one correction.
First order in h; the truncated memory adds an error that grows with t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fogen.fractional.methods import Method, Order, Solution
from fogen.fractional.weights import gl_coefficients


@dataclass(frozen=True)
class GrunwaldLetnikov(Method):
    """memory = L: the last L values (None: full memory)."""
    alpha: float
    h: float
    memory_steps: int | None = None

    memory = "short"
    implicit = False
    order = Order(1.0)

    def _run(self, f, jacobian, y0, n_steps) -> Solution:
        alpha, h = self.alpha, self.h
        dim = y0.size
        L = n_steps if self.memory_steps is None else int(self.memory_steps)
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
        return Solution(t, Y)

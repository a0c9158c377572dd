"""Diethelm-Ford-Freed fractional Adams-Bashforth-Moulton PECE (full memory),
uniform grid t_n = n h from t = 0:

    y^P_{n+1} = y0 + h^a/Gamma(a+1) sum_{j=0}^{n} b_{n-j} f_j,     b_k = (k+1)^a - k^a
    y_{n+1}   = y0 + h^a/Gamma(a+2) (f(t_{n+1}, y^P) + sum_{j=0}^{n} a_{j,n+1} f_j)

(product rectangle predictor, product trapezoidal corrector; weights.py).  The history
sums run by the online fast convolution of product_integration.py (O(N log^2 N), O(N)
memory).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fogen.fractional.methods import Method, Order, Solution
from fogen.fractional.product_integration import online_convolution
from fogen.fractional.weights import explicit_rectangle_weights, uniform_weights


@dataclass(frozen=True)
class AdamsBashforthMoulton(Method):
    """The DFF ABM PECE (baseline): its predictor's O(h^(1+a)) defect limits it to
    min(2, 1 + a) on smooth solutions."""
    alpha: float
    h: float

    memory = "full"
    implicit = False
    order = Order(1.0, 1.0, cap=2.0)

    def _run(self, f, jacobian, y0, n_steps) -> Solution:
        alpha, h = self.alpha, self.h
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
            return Solution(t, Y)
        c, R = uniform_weights(alpha, h, n_steps)
        b = explicit_rectangle_weights(alpha, h, n_steps)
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
        return Solution(t, Y)

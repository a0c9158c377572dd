"""Product-trapezoidal PECE for D^alpha y = f(t, y) on full memory (the reference), its
grid and the online convolution every full-memory method sums its history with.

The scheme (see docs/integrator.md):

    y(t) = y0 + 1/Gamma(alpha) int_0^t (t - s)^(alpha-1) f(s, y(s)) ds

with f replaced by its piecewise-linear interpolant on the grid
t_0 = 0 < t_1 < ... (graded start-up substeps in [0, nb h], then t = p h).
Integrating the kernel exactly against the hat functions gives the
product-trapezoidal weights (weights.py); at each node

    C_q      = y0 + sum_{j < q} w_{q,j} f_j            (known part)
    y^P_q    = C_q + w_{q,q} f_{q-1}                   (predict: f_q ~ f_{q-1})
    y_q      = C_q + w_{q,q} f(t_q, y^P_q)             (correct)
    f_q      = f(t_q, y_q)                             (evaluate, commit)

`FullMemoryPECE` keeps every f value and uses exact weights over the
whole history: it is the reference the fixed-memory scheme
(`fixed_memory.py`) is measured against (same grid, same predictor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fogen.fractional.methods import Method, Order, Solution
from fogen.fractional.weights import block_weights, fine_weights, uniform_weights


def block_steps(h: float, tau: np.ndarray) -> int:
    """nb: the start-up block spans [0, nb h] (tau[-1] = nb h)."""
    nb = int(round(tau[-1] / h))
    if nb < 1 or abs(tau[-1] - nb * h) > 1e-12 * tau[-1]:
        raise ValueError("start-up block must end at a multiple of h")
    return nb


def make_grid(h: float, n_steps: int, tau: np.ndarray) -> np.ndarray:
    """All nodes: the start-up nodes tau (tau[-1] = nb h) then p h, p = nb+1..n_steps."""
    nb = block_steps(h, tau)
    return np.concatenate([tau, h * np.arange(nb + 1, n_steps + 1, dtype=float)])


_DIRECT = 64          # base block: direct sequential sums
_FFT_MIN = 256        # below this the far-field block product is done directly


def online_convolution(n: int, dim: int, kernels, step) -> np.ndarray:
    """Sequential history sums in O(n log^2 n) (recursive halving with
    fast convolution of each finished half into the next one).

    For u = 0..n-1 in order: acc[k][:, u] = sum_{v < u} kernels[k][u - v] src[:, v]
    (complete once all v < u are known), then src[:, u] = step(u, [acc[k][:, u]]).
    kernels[k] must have length >= n (index = distance).  Returns src.
    """
    from scipy.signal import fftconvolve

    src = np.zeros((dim, n))
    acc = [np.zeros((dim, n)) for _ in kernels]

    def far(lo, mid, hi):
        L = hi - lo
        for a, ker in zip(acc, kernels):
            if mid - lo >= _FFT_MIN:
                conv = fftconvolve(src[:, lo:mid], ker[None, :L], axes=1)
                a[:, mid:hi] += conv[:, mid - lo:L]
            else:
                # T[i, v] = ker[mid + i - v - lo'] for target mid+i, source lo+v
                idx = (np.arange(mid, hi)[:, None] - np.arange(lo, mid)[None, :])
                a[:, mid:hi] += src[:, lo:mid] @ ker[idx].T

    def rec(lo, hi):
        if hi - lo <= _DIRECT:
            for u in range(lo, hi):
                if u > lo:
                    for a, ker in zip(acc, kernels):
                        a[:, u] += src[:, lo:u] @ ker[u - lo:0:-1]
                src[:, u] = step(u, [a[:, u] for a in acc])
            return
        mid = (lo + hi) // 2
        rec(lo, mid)
        far(lo, mid, hi)
        rec(mid, hi)

    if n > 0:
        rec(0, n)
    return src


@dataclass(frozen=True)
class FullMemoryPECE(Method):
    """Full-memory product-trapezoidal PECE (the reference): exact weights over the whole
    history, O(N) memory, O(N log^2 N) work (online fast convolution).  The grid is tau
    (start-up nodes in [0, nb h], default [0, h], i.e. no grading) followed by p h up to
    n_steps h."""
    alpha: float
    h: float
    tau: tuple[float, ...] | None = None

    memory = "full"
    implicit = False
    order = Order(1.0, 2.0, cap=2.0)
    supports_graded_startup = True

    def __post_init__(self):
        if self.tau is not None:
            object.__setattr__(self, "tau", tuple(float(v) for v in self.tau))

    def _run(self, f, jacobian, y0, n_steps) -> Solution:
        alpha, h = self.alpha, self.h
        tau = np.array(self.tau if self.tau is not None else (0.0, h))
        dim = y0.size
        m = len(tau) - 1
        t = make_grid(h, n_steps, tau)
        ntot = len(t)
        Y = np.empty((ntot, dim))
        Fb = np.empty((dim, m + 1))         # f on the start-up block
        Y[0] = y0
        Fb[:, 0] = f(0.0, y0)
        if alpha == 1.0:
            fl = Fb[:, 0]
            for q in range(1, ntot):
                dt = t[q] - t[q - 1]
                C = Y[q - 1] + 0.5 * dt * fl
                yp = C + 0.5 * dt * fl
                Y[q] = C + 0.5 * dt * f(t[q], yp)
                fl = f(t[q], Y[q])
            return Solution(t, Y)

        # start-up block
        for k, row in enumerate(fine_weights(alpha, tau), start=1):
            C = y0 + Fb[:, :k] @ row[:-1]
            w = row[-1]
            yp = C + w * Fb[:, k - 1]
            Y[k] = C + w * f(t[k], yp)
            Fb[:, k] = f(t[k], Y[k])
        nb = block_steps(h, tau)
        if n_steps <= nb:
            return Solution(t, Y)
        nu = n_steps - nb                   # uniform nodes p = nb+1..n_steps, u = p - nb - 1
        c, R = uniform_weights(alpha, h, n_steps)
        P = np.arange(nb + 1, n_steps + 1)
        base = np.empty((dim, nu))          # y0 + block part (incl. right half at nb h)
        chunk = 8192
        for p0 in range(0, nu, chunk):
            Pc = P[p0:p0 + chunk]
            Bf = block_weights(alpha, tau, Pc * h)
            Bf[:, m] += R[Pc - nb]
            base[:, p0:p0 + chunk] = y0[:, None] + Fb @ Bf.T
        w = c[0]
        state = {"fl": Fb[:, m]}

        def step(u, accs):
            q = m + 1 + u
            C = base[:, u] + accs[0]
            yp = C + w * state["fl"]
            Y[q] = C + w * f(t[q], yp)
            fq = np.asarray(f(t[q], Y[q]), dtype=float)
            state["fl"] = fq
            return fq

        online_convolution(nu, dim, [c], step)
        return Solution(t, Y)

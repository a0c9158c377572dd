"""Product-trapezoidal PECE for D^alpha y = f(t, y): weights and the
full-memory reference solver.

The scheme (see docs/integrator.md):

    y(t) = y0 + 1/Gamma(alpha) int_0^t (t - s)^(alpha-1) f(s, y(s)) ds

with f replaced by its piecewise-linear interpolant on the grid
t_0 = 0 < t_1 < ... (graded start-up substeps in [0, h], then t = p h).
Integrating the kernel exactly against the hat functions gives the
product-trapezoidal weights; at each node

    C_q      = y0 + sum_{j < q} w_{q,j} f_j            (known part)
    y^P_q    = C_q + w_{q,q} f_{q-1}                   (predict: f_q ~ f_{q-1})
    y_q      = C_q + w_{q,q} f(t_q, y^P_q)             (correct)
    f_q      = f(t_q, y_q)                             (evaluate, commit)

`solve_full_memory` keeps every f value and uses exact weights over the
whole history: it is the reference the fixed-memory scheme
(`fixed_memory.py`) is measured against (same grid, same predictor).

Weights are computed in double without cancellation: intervals next to the
target in closed form, all others by 16-point Gauss-Legendre (the kernel is
analytic there, the singularity at least one interval length away, so the
rule is exact to rounding).  These serve the references (any length).

The tables a scheme emits (fixed_memory: the window, the start-up rows, the
graded substeps) come from the `table_*` functions instead: the closed form of
every interval in mpmath at TABLE_DPS digits, rounded once, so that they are
bit-identical on every machine (numpy's power and sums are not; see
fogen/fractional/detmath.py).  With A = t - a, B = t - b, L = b - a,

    w_a = [ (A^(a+1) - B^(a+1))/(a+1) - B (A^a - B^a)/a ] / (L Gamma(a))
    w_b = [ A (A^a - B^a)/a - (A^(a+1) - B^(a+1))/(a+1) ] / (L Gamma(a))

(the cancellation costs at most 2 log10(A/L) digits, below 20 here).
"""

from __future__ import annotations

import math
from typing import Callable

import mpmath
import numpy as np

_GL_N = 16
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_N)


def interval_weights(alpha: float, a, b, t):
    """Weights (w_a, w_b) of the hat values at a and b for
    1/Gamma(alpha) int_a^b (t - s)^(alpha-1) [f_a (b-s)/(b-a) + f_b (s-a)/(b-a)] ds,
    t >= b.  Arrays broadcast.  Requires t - b == 0 or t - b >= (b - a)/2.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    t = np.asarray(t, dtype=float)
    a, b, t = np.broadcast_arrays(a, b, t)
    L = b - a
    d = t - b
    wa = np.empty(a.shape)
    wb = np.empty(a.shape)
    adj = d == 0.0
    g2 = math.gamma(alpha + 2.0)
    if np.any(adj):
        La = L[adj] ** alpha
        wb[adj] = La / g2
        wa[adj] = alpha * La / g2
    far = ~adj
    if np.any(far):
        if np.any(d[far] < 0.5 * L[far]):
            raise ValueError("interval_weights: target too close to a non-adjacent interval")
        Lf = L[far][..., None]
        af = a[far][..., None]
        tf = t[far][..., None]
        xi = 0.5 * (_GL_X + 1.0)                 # in [0, 1]: position within the interval
        s = af + Lf * xi
        ker = (tf - s) ** (alpha - 1.0) * (0.5 * _GL_W) * Lf
        wb[far] = np.sum(ker * xi, axis=-1) / math.gamma(alpha)
        wa[far] = np.sum(ker * (1.0 - xi), axis=-1) / math.gamma(alpha)
    return wa, wb


def graded_substeps(h: float, m: int, r: float, nb: int = 1) -> np.ndarray:
    """Start-up nodes tau_i = nb h (i/m)^r, i = 0..m (tau_m = nb h exactly)."""
    i = np.arange(m + 1, dtype=float)
    tau = nb * h * (i / m) ** r
    tau[-1] = nb * h
    return tau


def uniform_weights(alpha: float, h: float, n: int):
    """Distance weights of the uniform part (nodes p h, p >= 1).

    Returns (c, R):
      c[d], d = 0..n: full hat weight of the node at distance d h from the
             target (c[0] = h^alpha/Gamma(alpha+2) is the implicit weight);
      R[d], d = 1..n: right half only (the node whose left half lies in the
             start-up block or in the exponential history), R[0] = 0.
    """
    d = np.arange(n + 1, dtype=float)
    # interval [t-(d+1), t-d] in units of h: weights (wa(d), wb(d))
    wa, wb = interval_weights(alpha, -(d + 1.0), -d, np.zeros_like(d))
    scale = h ** alpha
    c = np.empty(n + 1)
    c[0] = wb[0]
    c[1:] = wb[1:] + wa[:-1]
    R = np.zeros(n + 1)
    R[1:] = wa[:-1]
    return c * scale, R * scale


def block_weights(alpha: float, tau: np.ndarray, t) -> np.ndarray:
    """Weights of the start-up block values F_0..F_m (nodes tau) for targets
    t >= tau[-1] (array, shape (T,)): the integral over [0, tau_m] only, so
    the last entry holds the left half of the hat at tau_m.  Shape (T, m+1)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    m = len(tau) - 1
    out = np.zeros((t.size, m + 1))
    for i in range(m):
        wa, wb = interval_weights(alpha, tau[i], tau[i + 1], t)
        out[:, i] += wa
        out[:, i + 1] += wb
    return out


def fine_weights(alpha: float, tau: np.ndarray) -> list[np.ndarray]:
    """Rows for the start-up targets tau_k, k = 1..m: weights of F_0..F_k
    (the last one is the implicit weight)."""
    rows = []
    for k in range(1, len(tau)):
        row = np.zeros(k + 1)
        for i in range(k):
            wa, wb = interval_weights(alpha, tau[i], tau[i + 1], tau[k])
            row[i] += float(wa)
            row[i + 1] += float(wb)
        rows.append(row)
    return rows


# -- exact tables (mpmath, rounded once) -------------------------------------------

TABLE_DPS = 50


def _hat_mp(alpha, a, b, t):
    """(w_a, w_b) of interval [a, b] for target t >= b as mpf (closed form above)."""
    A, B, L = t - a, t - b, b - a
    I0 = (A ** alpha - B ** alpha) / alpha
    I1 = (A ** (alpha + 1) - B ** (alpha + 1)) / (alpha + 1)
    g = L * mpmath.gamma(alpha)
    return (I1 - B * I0) / g, (A * I0 - I1) / g


def table_substeps(h: float, m: int, r: float, nb: int = 1) -> np.ndarray:
    """graded_substeps(h, m, r, nb), each node from mpmath rounded once."""
    with mpmath.workdps(TABLE_DPS):
        H = nb * mpmath.mpf(h)
        tau = [float(H * (mpmath.mpf(i) / m) ** mpmath.mpf(r)) for i in range(m + 1)]
    tau[-1] = nb * h
    return np.array(tau)


def table_uniform_weights(alpha: float, h: float, n: int):
    """uniform_weights(alpha, h, n), exact and rounded once: (c, R)."""
    with mpmath.workdps(TABLE_DPS):
        a = mpmath.mpf(alpha)
        scale = mpmath.mpf(h) ** a
        wa, wb = zip(*(_hat_mp(a, mpmath.mpf(-(d + 1)), mpmath.mpf(-d), mpmath.mpf(0)) for d in range(n + 1)))
        c = [wb[0]] + [wb[d] + wa[d - 1] for d in range(1, n + 1)]
        R = [mpmath.mpf(0)] + [wa[d - 1] for d in range(1, n + 1)]
        return np.array([float(v * scale) for v in c]), np.array([float(v * scale) for v in R])


def table_block_weights(alpha: float, tau: np.ndarray, t) -> np.ndarray:
    """block_weights(alpha, tau, t), exact and rounded once (tau and t as given, in double)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    m = len(tau) - 1
    out = np.zeros((t.size, m + 1))
    with mpmath.workdps(TABLE_DPS):
        a = mpmath.mpf(alpha)
        nodes = [mpmath.mpf(float(v)) for v in tau]
        for row, target in enumerate(t):
            acc = [mpmath.mpf(0)] * (m + 1)
            for i in range(m):
                wa, wb = _hat_mp(a, nodes[i], nodes[i + 1], mpmath.mpf(float(target)))
                acc[i] += wa
                acc[i + 1] += wb
            out[row] = [float(v) for v in acc]
    return out


def table_fine_weights(alpha: float, tau: np.ndarray) -> list[np.ndarray]:
    """fine_weights(alpha, tau), exact and rounded once."""
    rows = []
    with mpmath.workdps(TABLE_DPS):
        a = mpmath.mpf(alpha)
        nodes = [mpmath.mpf(float(v)) for v in tau]
        for k in range(1, len(tau)):
            acc = [mpmath.mpf(0)] * (k + 1)
            for i in range(k):
                wa, wb = _hat_mp(a, nodes[i], nodes[i + 1], nodes[k])
                acc[i] += wa
                acc[i + 1] += wb
            rows.append(np.array([float(v) for v in acc]))
    return rows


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


RHS = Callable[[float, np.ndarray], np.ndarray]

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


def solve_full_memory(alpha: float, f: RHS, y0, h: float, n_steps: int,
                      tau: np.ndarray | None = None):
    """Full-memory product-trapezoidal PECE (the reference).

    f(t, y) -> array like y.  The grid is tau (start-up nodes in [0, nb h],
    default [0, h], i.e. no grading) followed by p h up to n_steps h.
    Returns (t, y) with y of shape (len(t), dim).  Exact weights over the
    whole history; O(N) memory, O(N log^2 N) work (online fast convolution).
    """
    y0 = np.atleast_1d(np.asarray(y0, dtype=float))
    dim = y0.size
    if tau is None:
        tau = np.array([0.0, h])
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
        return t, Y

    # start-up block
    for k, row in enumerate(fine_weights(alpha, tau), start=1):
        C = y0 + Fb[:, :k] @ row[:-1]
        w = row[-1]
        yp = C + w * Fb[:, k - 1]
        Y[k] = C + w * f(t[k], yp)
        Fb[:, k] = f(t[k], Y[k])
    nb = block_steps(h, tau)
    if n_steps <= nb:
        return t, Y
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
    return t, Y

"""The weights of every rule in fogen/fractional: product trapezoid, product rectangle,
L1 and Grunwald-Letnikov, in double (the references, any length) and exact (the tables a
scheme emits).

Product trapezoid (product_integration.py, fixed_memory.py, abm.py's corrector, the
implicit trapezoid).  y(t) = y0 + 1/Gamma(alpha) int_0^t (t - s)^(alpha-1) f(s) ds with f
replaced by its piecewise-linear interpolant on the grid t_0 = 0 < t_1 < ... (graded
start-up substeps tau_i = nb h (i/m)^r in [0, nb h], then t = p h): integrating the kernel
exactly against the hat functions gives the weights.  In double without cancellation:
intervals next to the target in closed form, all others by 16-point Gauss-Legendre (the
kernel is analytic there, the singularity at least one interval length away, so the rule
is exact to rounding).

The tables a scheme emits (fixed_memory: the window, the start-up rows, the graded
substeps) come from the `table_*` functions instead: the closed form of every interval in
mpmath at TABLE_DPS digits, rounded once, so that they are bit-identical on every machine
(numpy's power and sums are not; see fogen/fractional/detmath.py).  With A = t - a,
B = t - b, L = b - a,

    w_a = [ (A^(a+1) - B^(a+1))/(a+1) - B (A^a - B^a)/a ] / (L Gamma(a))
    w_b = [ A (A^a - B^a)/a - (A^(a+1) - B^(a+1))/(a+1) ] / (L Gamma(a))

(the cancellation costs at most 2 log10(A/L) digits, below 20 here).

Product rectangle (abm.py's predictor, stability.py's ZOH loop, the implicit backward
Euler): f constant on each step, b_k = h^a ((k+1)^a - k^a)/Gamma(1+a) the weight of the
step whose lags are [k h, (k+1) h].

L1 (l1.py, differentiator.py): the Caputo derivative of the piecewise-linear interpolant,
b_d = h^(-a)/Gamma(2-a) ((d+1)^(1-a) - d^(1-a)) the weight of the difference at lag d.

Grunwald-Letnikov (grunwald.py): g_j = (-1)^j binom(a, j).
"""

from __future__ import annotations

import math

import mpmath
import numpy as np

TABLE_DPS = 50
_GL_N = 16
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_N)


# -- product trapezoid, in double ------------------------------------------------------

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


# -- product trapezoid, exact tables (mpmath, rounded once) ---------------------------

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


# -- product rectangle, L1, Grunwald-Letnikov -------------------------------------------

def rectangle_weights(alpha: float, h: float, n: int) -> np.ndarray:
    """b_k = h^a ((k+1)^a - k^a)/Gamma(1+a), k = 0..n: the weight of f on the step with lags
    [k h, (k+1) h] (b_0 = h^a/Gamma(1+a) is backward Euler's implicit weight; the explicit
    rule's weight at distance d >= 1 is b_{d-1}); (k+1)^a - k^a = k^a expm1(a log1p(1/k))
    without cancellation."""
    k = np.arange(n + 1, dtype=float)
    b = np.empty(n + 1)
    b[0] = 1.0
    b[1:] = k[1:] ** alpha * np.expm1(alpha * np.log1p(1.0 / k[1:]))
    return b * h ** alpha / math.gamma(1.0 + alpha)


def explicit_rectangle_weights(alpha: float, h: float, n: int) -> np.ndarray:
    """The explicit (left end point) product rectangle by distance d = 0..n: w_0 = 0 (the
    target itself), w_d = b_{d-1} of rectangle_weights."""
    return np.concatenate([[0.0], rectangle_weights(alpha, h, n - 1)])


def l1_weights(alpha: float, h: float, n: int) -> np.ndarray:
    """b_0..b_{n-1}, without cancellation: (d+1)^beta - d^beta = d^beta expm1(beta log1p(1/d))."""
    beta = 1.0 - float(alpha)
    d = np.arange(n, dtype=float)
    b = np.ones(n)
    if n > 1:
        b[1:] = d[1:] ** beta * np.expm1(beta * np.log1p(1.0 / d[1:]))
    return b * (h ** -alpha / math.gamma(2.0 - alpha))


def table_l1_weights(alpha: float, h: float, n: int) -> tuple[float, ...]:
    """l1_weights(alpha, h, n), exact (40 digits) and rounded once: the differentiator's window."""
    with mpmath.workdps(40):
        a = mpmath.mpf(alpha)
        c = mpmath.mpf(h) ** (-a) / mpmath.gamma(2 - a)
        return tuple(float(c * ((d + 1) ** (1 - a) - mpmath.mpf(d) ** (1 - a))) for d in range(n))


def gl_coefficients(alpha: float, n: int) -> np.ndarray:
    """g_0..g_n of Grunwald-Letnikov, g_j = (-1)^j binom(alpha, j), by the recursion."""
    g = np.empty(n + 1)
    g[0] = 1.0
    for j in range(1, n + 1):
        g[j] = g[j - 1] * (1.0 - (alpha + 1.0) / j)
    return g

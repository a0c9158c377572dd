"""Fixed-memory product-trapezoidal PECE: scheme design and the Python
version of the algorithm the C template implements (same order of
operations, so C and Python agree to rounding).

At a uniform target t_p = p h (p >= nb + K) the known part of the corrector is

    C_p = y0 + sum_m Z_m + R_K f_{p-K} + sum_{d=1}^{K-1} c_d f_{p-d}

      * window: the last K values f_{p-K} .. f_{p-1}, exact product-
        trapezoidal weights c_d (R_K: right half of the hat at f_{p-K});
      * history [0, t_{p-K}]: the kernel is replaced by
        sum_m W_m exp(-lambda_m tau) (kernel.py, valid for tau >= K h), so
        Z_m = W_m e^{-lambda_m K h} int_0^{t_{p-K}} e^{-lambda_m (t_{p-K}-s)} f~(s) ds
        obeys the exact recursion for piecewise-linear f~
            Z_m <- E_m Z_m + P_m f_{j} + Q_m f_{j+1},   E_m = e^{-lambda_m h}.
Then y^P = C_p + c_0 f_{p-1}, y_p = C_p + c_0 f(t_p, y^P).

Stored modes (docs/integrator.md#shifted-modes): the state keeps
Y_m = Z_m - Q_m f_{j+1} (f_{j+1} = the oldest window value), whose update
needs one product less,

    Y_m <- E_m Y_m + B_m f_j,   B_m = P_m + E_m Q_m,

and sum_m Z_m = sum_m Y_m + (sum_m Q_m) f_{p-K}, so the oldest window value
gets the weight R = R_K + sum_m Q_m. B, R and the fold table (G minus Q in
its last column) are computed in 40 digits. sum_m Y_m is taken in LANES = 4
partial sums (mode m into lane m mod 4, each left to right, then
(s_0 + s_1) + (s_2 + s_3)), so the C loop vectorizes under strict IEEE flags.

Start-up: the block [0, nb h] is covered by m graded substeps
tau_i = nb h (i/m)^r (or, with graded start-up off, nb = m = 1: the plain
uniform grid).  Its values F_0..F_{m-1} are kept in the mode slots (unused
until the history starts, so M >= m is enforced); while the block is inside
the window its weights are exact (tables `early`), and when it leaves the
window it is folded into the modes exactly (table G; stored: Gy = G - Q e_m').

Memory per state: K (window) + M (modes) + 2 (y0 and C) doubles; everything
else is shared constant tables.  alpha = 1 degenerates to the trapezoidal
(Heun) PECE with 2 doubles per state (C and the last f).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mpmath
import numpy as np

from fogen.fractional.kernel import SOEScheme, design_soe
from fogen.fractional.methods import Method, Order, Solution
from fogen.fractional.weights import (
    table_block_weights,
    table_fine_weights,
    table_substeps,
    table_uniform_weights,
)

DEFAULT_WINDOW = 4
DEFAULT_MARGIN = 10.0
GRADED_M = 16        # substeps of the graded start-up block
GRADED_R = 3.0       # grading exponent tau_i = nb h (i/m)^r
GRADED_NB = 4        # the block spans [0, nb h]
LANES = 4            # partial sums of the mode sum (the C's vector-friendly order)


@dataclass(frozen=True)
class Startup:
    """Start-up block: m substeps tau_0 = 0 < ... < tau_m = nb h."""
    m: int
    r: float
    nb: int
    tau: tuple[float, ...]                      # m + 1 nodes
    fine: tuple[tuple[float, ...], ...]         # row k-1: target tau_k, weights of F_0..F_k
    early: tuple[tuple[float, ...], ...]        # row i: target (nb+1+i) h, weights of F_0..F_m (F_m = f at nb h incl. its right half)
    Gy: tuple[tuple[float, ...], ...]           # M x (m+1): stored modes Y^{(nb)} = Z^{(nb)} - Q F_m

    @property
    def graded(self) -> bool:
        return self.m > 1


@dataclass(frozen=True)
class FixedMemoryScheme(SOEScheme):
    E: tuple[float, ...]            # exp(-lambda_m h)
    B: tuple[float, ...]            # P + E Q: update of the stored (shifted) modes
    c: tuple[float, ...]            # c_0..c_{K-1} (c_0 = implicit weight)
    r_oldest: float                 # R_K + sum Q: weight of the oldest window value with shifted modes
    plain: Startup | None
    graded: Startup | None

    @property
    def kernel_alpha(self) -> float:
        return self.alpha

    @property
    def memory_per_state(self) -> int:
        """Doubles one state costs (window + modes + y0 + C)."""
        if self.classical:
            return 2
        return self.K + self.M + 2

    def startup(self, graded_startup: bool) -> Startup | None:
        if self.classical:
            return None
        if graded_startup and self.graded is not None:
            return self.graded
        return self.plain


def _mode_coefficients(lam, W, h, lag, r_edge):
    """E, B = P + E Q for each mode and R_K + sum Q (mpmath, 40 digits), with
    P, Q the mode coefficients of the older and the newer value, S = W exp(-lam lag)."""
    E, B = [], []
    with mpmath.workdps(40):
        hh = mpmath.mpf(h)
        q_sum = mpmath.mpf(0)
        for l, w in zip(lam, W):
            l = mpmath.mpf(l)
            S = mpmath.mpf(w) * mpmath.exp(-l * mpmath.mpf(lag))
            e = mpmath.exp(-l * hh)
            A0 = -mpmath.expm1(-l * hh) / l
            A1 = (1 - e * (1 + l * hh)) / (l * l * hh)
            p, q = S * A1, S * (A0 - A1)
            E.append(float(e))
            B.append(float(p + e * q))
            q_sum += q
        r_oldest = float(mpmath.mpf(r_edge) + q_sum)
    return tuple(E), tuple(B), r_oldest


def _block_to_modes(lam, W, tau, lag, h):
    """Gy[m][i]: G[m][i] = W_m e^{-lam lag} int_0^{T_b} e^{-lam (T_b - s)} phi_i(s) ds with
    Q_m (step h) subtracted in the last column (the stored modes)."""
    Tb = tau[-1]
    shifted = []
    with mpmath.workdps(40):
        hh = mpmath.mpf(h)
        for l, w in zip(lam, W):
            l = mpmath.mpf(l)
            S = mpmath.mpf(w) * mpmath.exp(-l * mpmath.mpf(lag))
            row = [mpmath.mpf(0)] * len(tau)
            for i in range(len(tau) - 1):
                d = mpmath.mpf(tau[i + 1]) - mpmath.mpf(tau[i])
                decay = mpmath.exp(-l * (mpmath.mpf(Tb) - mpmath.mpf(tau[i + 1])))
                e = mpmath.exp(-l * d)
                A0 = -mpmath.expm1(-l * d) / l
                A1 = (1 - e * (1 + l * d)) / (l * l * d)
                row[i] += S * decay * A1
                row[i + 1] += S * decay * (A0 - A1)
            e = mpmath.exp(-l * hh)
            q = S * (-mpmath.expm1(-l * hh) / l - (1 - e * (1 + l * hh)) / (l * l * hh))
            row[-1] -= q
            shifted.append(tuple(float(v) for v in row))
    return tuple(shifted)


def _make_startup(alpha, h, K, lam, W, m, r, nb) -> Startup:
    tau = table_substeps(h, m, r, nb) if m > 1 else np.array([0.0, nb * h])
    fine = tuple(tuple(float(v) for v in row) for row in table_fine_weights(alpha, tau))
    _, R = table_uniform_weights(alpha, h, K)
    early = []
    for i in range(K - 1):
        p = nb + 1 + i
        row = table_block_weights(alpha, tau, np.array([p * h]))[0]
        row[m] += R[p - nb]
        early.append(tuple(float(v) for v in row))
    Gy = _block_to_modes(lam, W, tau, K * h, h)
    return Startup(m, float(r), nb, tuple(float(v) for v in tau), fine, tuple(early), Gy)


@lru_cache(maxsize=64)
def design_scheme(alpha: float, h: float, horizon: float, tol: float = 1e-9,
                  graded_startup: bool = True, window: int = DEFAULT_WINDOW,
                  margin: float = DEFAULT_MARGIN) -> FixedMemoryScheme:
    """Design the fixed-memory scheme for D^alpha y = f(t, y), step h.

    The kernel is fitted (relative error <= tol) on [window h, margin horizon],
    so a scheme designed for `horizon` stays within tolerance up to at least
    margin x horizon (default 10x); the exact end of validity is
    `valid_horizon` and the C integrator reports passing it
    (beyond_horizon).  With graded_startup the graded start-up tables are
    generated too (the C init then chooses at run time).

    The result is cached on disk (fogen.fractional.scheme_cache: the user
    cache dir, keyed by every argument, fogen's version and the source of
    fogen/fractional), and is bit-identical to `design_scheme_fresh`."""
    from fogen.fractional.scheme_cache import cached_scheme

    return cached_scheme(alpha, h, horizon, tol, graded_startup, window, margin)


def design_scheme_fresh(alpha: float, h: float, horizon: float, tol: float = 1e-9,
                        graded_startup: bool = True, window: int = DEFAULT_WINDOW,
                        margin: float = DEFAULT_MARGIN) -> FixedMemoryScheme:
    """`design_scheme` without any cache. Bit-identical on every machine: the kernel fit
    runs on fogen.fractional.detmath and every table comes from mpmath, rounded once
    (no BLAS, no CPU-dispatched numpy function, no C library exp/pow)."""
    return _design(alpha, h, horizon, tol, graded_startup, window, margin)


def _design(alpha, h, horizon, tol, graded_startup, window, margin) -> FixedMemoryScheme:
    alpha = float(alpha)
    h = float(h)
    horizon = float(horizon)
    if not (0.0 < alpha <= 1.0):
        raise ValueError("design_scheme: need 0 < alpha <= 1")
    if not (h > 0.0 and horizon > 0.0 and tol > 0.0):
        raise ValueError("design_scheme: need h > 0, horizon > 0, tol > 0")
    if alpha == 1.0:
        return FixedMemoryScheme(alpha=alpha, h=h, horizon=horizon, fit_horizon=horizon, tol=tol, K=1, M=0,
                                 lam=(), soe_weight=(), kernel_rel_err=0.0, valid_horizon=math.inf,
                                 horizon_steps=2 ** 62, E=(), B=(), c=(0.5 * h,), r_oldest=0.0,
                                 plain=None, graded=None)
    K = int(window)
    if K < 2:
        raise ValueError("design_scheme: window must be >= 2")
    if margin < 1.0:
        raise ValueError("design_scheme: margin must be >= 1")
    fit_T = max(float(margin) * horizon, 2.0 * K * h)
    m_min = GRADED_M if graded_startup else 1
    soe = design_soe(alpha, K * h, fit_T, tol, min_modes=m_min)
    lam, W = soe.lam, soe.weight
    c, R = table_uniform_weights(alpha, h, K)
    E, B, r_oldest = _mode_coefficients(lam, W, h, K * h, R[K])
    plain = _make_startup(alpha, h, K, lam, W, 1, 1.0, 1)
    graded = _make_startup(alpha, h, K, lam, W, GRADED_M, GRADED_R, GRADED_NB) if graded_startup else None
    valid = soe.valid_until(tol)
    hsteps = int(math.floor(valid / h * (1.0 + 1e-12)))
    return FixedMemoryScheme(alpha=alpha, h=h, horizon=horizon, fit_horizon=fit_T, tol=float(tol), K=K,
                             M=len(lam), lam=lam, soe_weight=W, kernel_rel_err=soe.max_rel_err,
                             valid_horizon=valid, horizon_steps=hsteps, E=E, B=B,
                             c=tuple(float(v) for v in c[:K]), r_oldest=r_oldest, plain=plain, graded=graded)


def _seqsum(a, axis=0):
    """Left-to-right sum starting from 0 (the C loops' order; np.sum is pairwise)."""
    a = np.moveaxis(np.asarray(a), axis, 0)
    return np.cumsum(np.concatenate([np.zeros((1, *a.shape[1:])), a]), axis=0)[-1]


def lane_sum(z) -> np.ndarray:
    """sum over axis 0 in the C's order: LANES partial sums (row m into lane
    m mod LANES, each left to right from 0), then (s_0 + s_1) + (s_2 + s_3)."""
    z = np.asarray(z, dtype=float)
    s = [_seqsum(z[j::LANES]) for j in range(LANES)]
    return (s[0] + s[1]) + (s[2] + s[3])


class FixedMemoryIntegrator:
    """Python twin of the generated C integrator (same call sequence:
    init, then per node predict -> f(t, y_pred) -> correct -> f(t, y) -> commit;
    the window is a shift register, oldest value first, as in the C)."""

    def __init__(self, scheme: FixedMemoryScheme, y0, f0, graded_startup: bool = True):
        self.s = scheme
        y0 = np.array(y0, dtype=float).ravel()
        f0 = np.array(f0, dtype=float).ravel()
        self.dim = y0.size
        self.k = 0
        self.y0 = y0.copy()
        if scheme.classical:
            self.st = None
            self.flast = f0.copy()
            self.C = y0 + scheme.c[0] * f0
            return
        st = scheme.startup(graded_startup)
        self.st = st
        K, M = scheme.K, scheme.M
        self.z = np.zeros((M, self.dim))
        self.win = np.zeros((K, self.dim))
        self.z[0] = f0
        self.c = np.array(scheme.c)
        self.Ecol = np.array(scheme.E)[:, None]
        self.Bcol = np.array(scheme.B)[:, None]
        self.fine = [np.array(r)[:, None] for r in st.fine]
        self.early = [np.array(r)[:, None] for r in st.early]
        self.Gy = np.array(st.Gy)
        self.C = self.y0 + st.fine[0][0] * f0

    # -- queries -------------------------------------------------------
    def _implicit_weight(self) -> float:
        if self.st is not None and self.k < self.st.m:
            return self.st.fine[self.k][self.k + 1]
        return self.s.c[0]

    def _flast(self) -> np.ndarray:
        if self.st is None:
            return self.flast
        if self.k < self.st.m:
            return self.z[self.k]
        return self.win[min(self.k - self.st.m, self.s.K - 1)]

    def next_time(self) -> float:
        s = self.s
        if self.st is None:
            return (self.k + 1) * s.h
        if self.k + 1 <= self.st.m:
            return self.st.tau[self.k + 1]
        return (self.st.nb + (self.k + 1 - self.st.m)) * s.h

    def step_index(self) -> int:
        """p of the last committed node (its time is p h); -1 inside the block."""
        if self.st is None:
            return self.k
        if self.k < self.st.m:
            return -1
        return self.st.nb + self.k - self.st.m

    def beyond_horizon(self) -> bool:
        return self.step_index() > self.s.horizon_steps

    # -- the three calls -------------------------------------------------
    def predict(self) -> np.ndarray:
        return self.C + self._implicit_weight() * self._flast()

    def correct(self, f_pred) -> np.ndarray:
        return self.C + self._implicit_weight() * np.asarray(f_pred, dtype=float)

    def clamp(self, i: int, lo: float, hi: float, y, f) -> tuple[np.ndarray, np.ndarray]:
        """Projection of component i of a corrected y onto [lo, hi] through the history (the
        C's <core>_clamp): a y[i] outside becomes the bound b and f[i] = (b - C_i)/w, the value
        whose corrector gives b, so the committed history holds y[i] = b. Returns (y, f)."""
        y = np.array(y, dtype=float)
        f = np.array(f, dtype=float)
        if y[i] > hi or y[i] < lo:
            y[i] = hi if y[i] > hi else lo
            f[i] = (y[i] - self.C[i]) / self._implicit_weight()
        return y, f

    def commit(self, y_next, f_next) -> None:
        f_next = np.asarray(f_next, dtype=float).ravel()
        s = self.s
        k = self.k + 1
        self.k = k
        if s.classical:
            self.flast = f_next.copy()
            self.C = np.asarray(y_next, dtype=float).ravel() + s.c[0] * f_next
            return
        st = self.st
        m, K = st.m, s.K
        y0 = self.y0
        if k < m:                                  # inside the block
            self.z[k] = f_next
            row = self.fine[k]                     # target tau_{k+1}
            self.C = y0 + _seqsum(row[:k + 1] * self.z[:k + 1])
            return
        j = k - m                                  # p - nb: slot in the window
        if j < K:                                  # window filling
            self.win[j] = f_next
            if j < K - 1:                          # target p + 1 still sees the block exactly
                row = self.early[j]
                acc = _seqsum(row[:m] * self.z[:m]) + row[m, 0] * self.win[0]
                for i in range(1, j + 1):          # f at slot i has distance j + 1 - i
                    acc = acc + self.c[j + 1 - i] * self.win[i]
                self.C = y0 + acc
                return
            # j == K-1: the block leaves the window -> fold it into the (shifted) modes
            Fb = np.vstack([self.z[:m], self.win[0:1]])
            self.z = np.cumsum(self.Gy[:, :, None] * Fb[None, :, :], axis=1)[:, -1]   # from the first product
        else:                                      # steady state: Y <- E Y + B f_old, shift the window
            self.z = self.Ecol * self.z + self.Bcol * self.win[0]
            self.win[:-1] = self.win[1:].copy()
            self.win[-1] = f_next
        acc = lane_sum(self.z) + s.r_oldest * self.win[0]
        for d in range(1, K):
            acc = acc + self.c[d] * self.win[K - d]
        self.C = y0 + acc


@dataclass(frozen=True)
class FixedMemoryMethod(Method):
    """Base of the methods on a designed scheme (alpha and h are the scheme's); Solution.beyond:
    beyond_horizon after each node."""
    scheme: FixedMemoryScheme
    graded_startup: bool = True

    memory = "fixed"
    supports_graded_startup = True

    @property
    def alpha(self) -> float:
        return self.scheme.alpha

    @property
    def h(self) -> float:
        return self.scheme.h


@dataclass(frozen=True)
class FixedMemoryPECE(FixedMemoryMethod):
    """The emitted C's scheme through its Python twin: product-trapezoidal PECE, the history
    older than K steps in M modes (the deviation from FullMemoryPECE on the same grid is the
    kernel fit's, ~ tol I^a|f|)."""
    implicit = False
    order = Order(1.0, 2.0, cap=2.0)
    on_target = True

    def _run(self, f, jacobian, y0, n_steps) -> Solution:
        scheme = self.scheme
        it = FixedMemoryIntegrator(scheme, y0, f(0.0, y0), self.graded_startup)
        ts, ys, flags = [0.0], [y0.copy()], [False]
        while True:
            t = it.next_time()
            if t > n_steps * scheme.h * (1 + 1e-12):
                break
            yp = it.predict()
            y = it.correct(f(t, yp))
            it.commit(y, f(t, y))
            ts.append(t)
            ys.append(y)
            flags.append(it.beyond_horizon())
        return Solution(np.array(ts), np.array(ys), beyond=np.array(flags))

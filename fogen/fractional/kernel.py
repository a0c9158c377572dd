"""Sum-of-exponentials (SOE) compression of the Caputo kernel.

    k(tau) = tau^(alpha-1) / Gamma(alpha)
           = sin(pi alpha)/pi int_0^inf s^(-alpha) e^(-s tau) ds
           ~ sum_m W_m exp(-lambda_m tau)          for tau in [tau_min, tau_max]

with a bound on the *relative* error, max |SOE/k - 1| <= tol.

Construction (~0.1 s per mode count):
  1. scale tau = tau_min x, so the fit is of x^(alpha-1) on [1, X];
  2. nodes mu_j = exp(u_j) on a uniform grid in u = log s (the trapezoidal
     rule of the Laplace integral after s = e^u, geometrically convergent);
     the two ends of that grid are tuned by a small search;
  3. weights by linear least squares on the relative error (column-scaled
     QR), which replaces the slowly decaying quadrature tail by a few
     refined weights;
  4. the maximum relative error is measured on a dense geometric grid.
The smallest mode count meeting tol is kept.  Braess-Hackbusch give the best
possible count as ~ ln(16/tol) ln(8 X) / pi^2; this construction is a few
modes below it, and within one mode of the minimax fit with free nodes
(benchmarks/kernel_modes.py, docs/integrator.md#mode-count).

Determinism: the fit is ill-conditioned, so its last digits follow every
rounding difference.  It therefore runs on fogen.fractional.detmath (exactly
rounded elementwise operations, sums in a fixed order, no BLAS) with the
grids and the target values x^(alpha-1) from mpmath: the same
(alpha, tau_min, tau_max, tol) give bit-identical modes on every CPU, BLAS
kernel and thread count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mpmath
import numpy as np

from fogen.fractional import detmath

LSQ_POINTS_PER_MODE = 10     # least-squares points per mode
ERROR_POINTS = 1500          # geometric grid on which the relative error is measured
VALID_POINTS = 4000          # grid of valid_until


@dataclass(frozen=True)
class SOE:
    alpha: float
    tau_min: float
    tau_max: float            # fitted interval [tau_min, tau_max]
    lam: tuple[float, ...]    # decay rates lambda_m > 0
    weight: tuple[float, ...] # W_m
    max_rel_err: float        # measured on [tau_min, tau_max]

    @property
    def modes(self) -> int:
        return len(self.lam)

    def __call__(self, tau):
        """sum_m W_m exp(-lambda_m tau), elementwise (deterministic: detmath)."""
        tau = np.asarray(tau, dtype=float)
        flat = tau.reshape(-1)
        terms = detmath.exp(-np.multiply.outer(flat, np.array(self.lam))) * np.array(self.weight)
        return detmath.seq_sum(terms, axis=1).reshape(tau.shape)

    def rel_err(self, tau):
        """SOE(tau)/k(tau) - 1, with k(tau) from mpmath (rounded once)."""
        tau = np.asarray(tau, dtype=float)
        return self(tau) / kernel_values(self.alpha, tau) - 1.0

    def valid_until(self, tol: float, factor: float = 1000.0) -> float:
        """Largest tau (scanning [tau_max, factor tau_max] on a geometric grid) up to which
        the relative error stays <= tol."""
        tau = geometric_grid(self.tau_max, factor * self.tau_max, VALID_POINTS)
        bad = np.nonzero(np.abs(self.rel_err(tau)) > tol)[0]
        if bad.size == 0:
            return float(tau[-1])
        if bad[0] == 0:
            return float(self.tau_max)
        return float(tau[bad[0] - 1])


@dataclass(frozen=True)
class SOEScheme:
    """What a fixed-memory scheme is made of, for the integrator (fixed_memory.FixedMemoryScheme)
    and the differentiator (differentiator.DifferentiatorScheme): an exact window of K steps,
    the older history in the M modes of a sum-of-exponentials fit of its kernel."""
    alpha: float
    h: float
    horizon: float                  # requested design horizon T
    fit_horizon: float              # kernel fitted on [K h, fit_horizon] (= margin T)
    tol: float                      # relative kernel tolerance
    K: int                          # window (steps with exact weights)
    M: int                          # exponential modes
    lam: tuple[float, ...]          # lambda_m
    soe_weight: tuple[float, ...]   # W_m
    kernel_rel_err: float           # measured max |SOE/k - 1| on [K h, fit_horizon]
    valid_horizon: float            # t up to which the kernel error stays <= tol
    horizon_steps: int              # beyond_horizon once the step index exceeds this

    @property
    def classical(self) -> bool:
        return self.alpha == 1.0

    @property
    def kernel_alpha(self) -> float:
        """a of the fitted kernel tau^(a-1)/Gamma(a)."""
        raise NotImplementedError

    def soe(self) -> SOE:
        return SOE(self.kernel_alpha, self.K * self.h, self.fit_horizon, self.lam,
                   self.soe_weight, self.kernel_rel_err)


def geometric_grid(lo: float, hi: float, n: int) -> np.ndarray:
    """n points lo (hi/lo)^(i/(n-1)), i = 0..n-1, each from mpmath rounded once (ends exact)."""
    with mpmath.workdps(30):
        a, b = mpmath.mpf(lo), mpmath.mpf(hi)
        q = mpmath.log(b / a) / (n - 1)
        out = np.array([float(a * mpmath.exp(q * i)) for i in range(n)])
    out[0], out[-1] = lo, hi
    return out


def kernel_values(alpha: float, tau) -> np.ndarray:
    """tau^(alpha-1)/Gamma(alpha) for each element (mpmath, rounded once)."""
    tau = np.asarray(tau, dtype=float)
    with mpmath.workdps(30):
        a = mpmath.mpf(alpha)
        scale = 1 / mpmath.gamma(a)
        vals = [float(mpmath.mpf(t) ** (a - 1) * scale) for t in tau.reshape(-1)]
    return np.array(vals).reshape(tau.shape)


def _powers(x: np.ndarray, p: float) -> np.ndarray:
    with mpmath.workdps(30):
        pp = mpmath.mpf(p)
        return np.array([float(mpmath.mpf(v) ** pp) for v in x])


def _nodes(lo: float, hi: float, M: int) -> np.ndarray:
    """mu_j = exp(lo + j (hi - lo)/(M - 1)), j = 0..M-1 (mpmath, rounded once)."""
    with mpmath.workdps(30):
        a, b = mpmath.mpf(lo), mpmath.mpf(hi)
        if M == 1:
            return np.array([float(mpmath.exp(b))])
        d = (b - a) / (M - 1)
        return np.array([float(mpmath.exp(a + d * j)) for j in range(M)])


def _lsq(mu, xs, g):
    A = detmath.exp(-np.outer(xs, mu)) / g[:, None]
    s = np.abs(A).max(axis=0)
    s[s == 0] = 1.0
    return detmath.lstsq(A / s, np.ones_like(xs), rcond=1e-15) / s


def _max_rel(mu, w, xt, gt):
    soe = detmath.seq_sum(detmath.exp(-np.outer(xt, mu)) * w, axis=1)
    return float(np.abs(soe / gt - 1.0).max())


# The ends of the log-grid of nodes, u_0 = -ln X + a and u_{M-1} = b, on the lattice
# a = i/20, b = j/20 (exact decimals, so the search is the same everywhere).
_B_FIRST = tuple(j / 20 for j in range(28, 65, 4))      # 1.4 .. 3.2, with a = -1.5
_A_FIRST = tuple(i / 20 for i in range(-70, 11, 5))     # -3.5 .. 0.5
_B_REFINE = (-6, -4, -2, 2, 4, 6)                        # twentieths around the best b
_A_STEP, _B_STEP = 5, 2                                  # local search steps (twentieths)


class _Fitter:
    """Fits of x^(alpha-1) on [1, X] for one (alpha, X), by mode count M. The first M
    searches the ends (a, b) on a coarse grid; later ones start from the nearest M
    already fitted and move to better neighbours on the lattice until none is better."""

    def __init__(self, alpha: float, X: float):
        self.alpha, self.X = alpha, X
        self.xt = geometric_grid(1.0, X, ERROR_POINTS)
        self.gt = _powers(self.xt, alpha - 1.0)
        with mpmath.workdps(30):
            self.lnX = float(mpmath.log(mpmath.mpf(X)))
        self.fits: dict[int, tuple[np.ndarray, np.ndarray, float, int, int]] = {}

    def err(self, M: int) -> float:
        return self.fit(M)[2]

    def fit(self, M: int):
        """(mu, w, err, a20, b20) of the best ends found for M modes."""
        if M not in self.fits:
            self.fits[M] = self._search(M)
        return self.fits[M]

    def _search(self, M: int):
        xs = geometric_grid(1.0, self.X, LSQ_POINTS_PER_MODE * M)
        g = _powers(xs, self.alpha - 1.0)
        tried: dict[tuple[int, int], tuple] = {}

        def trial(a20: int, b20: int):
            if (a20, b20) not in tried:
                mu = _nodes(-self.lnX + a20 / 20, b20 / 20, M)
                w = _lsq(mu, xs, g)
                tried[a20, b20] = (mu, w, _max_rel(mu, w, self.xt, self.gt), a20, b20)
            return tried[a20, b20]

        def better(r, best):
            return best is None or r[2] < best[2]

        if not self.fits:                        # coarse search: b, then a, then b finer
            best = None
            for b in _B_FIRST:
                r = trial(-30, round(b * 20))
                best = r if better(r, best) else best
            for a in _A_FIRST:
                r = trial(round(a * 20), best[4])
                best = r if better(r, best) else best
            for db in _B_REFINE:
                r = trial(best[3], best[4] + db)
                best = r if better(r, best) else best
            return best
        near = min(self.fits, key=lambda m: (abs(m - M), m))
        best = trial(*self.fits[near][3:5])
        while True:                              # local search on the lattice
            a20, b20 = best[3], best[4]
            moves = [trial(a20 + da, b20 + db) for da, db in
                     ((-_A_STEP, 0), (_A_STEP, 0), (0, -_B_STEP), (0, _B_STEP))]
            step = min(moves, key=lambda r: r[2])
            if not step[2] < best[2]:
                return best
            best = step


@lru_cache(maxsize=64)
def fit_unit(alpha: float, X: float, M: int):
    """Fit x^(alpha-1) on [1, X] with M exponentials (coarse search of the ends).
    Returns (mu, w, err)."""
    mu, w, err, _, _ = _Fitter(alpha, X).fit(M)
    return mu, w, err


def braess_estimate(X: float, tol: float) -> int:
    return max(1, int(math.ceil(math.log(16.0 / tol) * math.log(8.0 * X) / math.pi ** 2)))


def _smallest_modes(fitter: _Fitter, tol: float, min_modes: int, max_modes: int) -> int:
    """The M >= min_modes with err(M) <= tol and err(M - 1) > tol (or M = min_modes), found
    from the Braess-Hackbusch estimate by jumps (the error falls by a factor ~2 per mode;
    a jump assumes 2.5, so it rarely overshoots) and then single steps."""
    err = fitter.err
    M = min(max(min_modes, braess_estimate(fitter.X, tol)), max_modes)
    while err(M) > tol:                         # too few: jump up until one passes
        if M == max_modes:
            raise ValueError(f"design_soe: tol {tol:g} not reached with {max_modes} modes")
        M = min(max_modes, M + max(1, int(math.log(err(M) / tol) / math.log(2.5))))
    while M > min_modes:                        # passes: jump down while the next one passes
        down = max(min_modes, M - max(1, int(math.log(tol / err(M)) / math.log(2.5))))
        if err(down) <= tol:
            M = down
            continue
        for up in range(down + 1, M):           # down fails: the first passing one above it
            if err(up) <= tol:
                return up
        return M
    return M


@lru_cache(maxsize=256)
def design_soe(alpha: float, tau_min: float, tau_max: float, tol: float,
               min_modes: int = 1, max_modes: int = 80) -> SOE:
    """Smallest-M SOE of tau^(alpha-1)/Gamma(alpha) on [tau_min, tau_max]
    with max relative error <= tol (bit-identical on every machine)."""
    if not (0.0 < alpha < 1.0):
        raise ValueError("design_soe: need 0 < alpha < 1")
    X = tau_max / tau_min
    fitter = _Fitter(alpha, X)              # one per design: the result depends on the arguments only
    M = _smallest_modes(fitter, tol, min_modes, max_modes)
    mu, w, err, _, _ = fitter.fit(M)
    with mpmath.workdps(30):
        tm = mpmath.mpf(tau_min)
        a = mpmath.mpf(alpha)
        scale = tm ** (a - 1) / mpmath.gamma(a)
        lam = tuple(float(mpmath.mpf(v) / tm) for v in mu)
        weight = tuple(float(mpmath.mpf(v) * scale) for v in w)
    return SOE(alpha, tau_min, tau_max, lam, weight, err)

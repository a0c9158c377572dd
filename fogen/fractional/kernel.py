"""Sum-of-exponentials (SOE) compression of the Caputo kernel.

    k(tau) = tau^(alpha-1) / Gamma(alpha)
           = sin(pi alpha)/pi int_0^inf s^(-alpha) e^(-s tau) ds
           ~ sum_m W_m exp(-lambda_m tau)          for tau in [tau_min, tau_max]

with a bound on the *relative* error, max |SOE/k - 1| <= tol.

Construction (deterministic, double precision, ~0.1 s per mode count):
  1. scale tau = tau_min x, so the fit is of x^(alpha-1) on [1, X];
  2. nodes mu_j = exp(u_j) on a uniform grid in u = log s (the trapezoidal
     rule of the Laplace integral after s = e^u, geometrically convergent);
     the two ends of that grid are tuned by a small search;
  3. weights by linear least squares on the relative error (column-scaled
     SVD solve), which replaces the slowly decaying quadrature tail by a few
     refined weights;
  4. the maximum relative error is measured on a dense geometric grid.
The smallest mode count meeting tol is kept.  Braess-Hackbusch give the best
possible count as ~ ln(16/tol) ln(8 X) / pi^2; this construction is a few
modes above it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from threadpoolctl import threadpool_limits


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
        tau = np.asarray(tau, dtype=float)
        return np.exp(-np.multiply.outer(tau, np.array(self.lam))) @ np.array(self.weight)

    def rel_err(self, tau):
        tau = np.asarray(tau, dtype=float)
        k = tau ** (self.alpha - 1.0) / math.gamma(self.alpha)
        return self(tau) / k - 1.0

    def valid_until(self, tol: float, factor: float = 1000.0) -> float:
        """Largest tau (scanning [tau_max, factor tau_max]) up to which the
        relative error stays <= tol."""
        tau = np.geomspace(self.tau_max, factor * self.tau_max, 4000)
        bad = np.nonzero(np.abs(self.rel_err(tau)) > tol)[0]
        if bad.size == 0:
            return float(tau[-1])
        if bad[0] == 0:
            return float(self.tau_max)
        return float(tau[bad[0] - 1])


def _lsq(mu, xs, g):
    import scipy.linalg              # here, not at import: a cached design never needs it

    A = np.exp(-np.outer(xs, mu)) / g[:, None]
    s = np.abs(A).max(axis=0)
    s[s == 0] = 1.0
    w = scipy.linalg.lstsq(A / s, np.ones_like(xs), cond=1e-15,
                           lapack_driver="gelsy", check_finite=False)[0]
    return w / s


def _max_rel(mu, w, alpha, xt, gt):
    return float(np.abs((np.exp(-np.outer(xt, mu)) @ w) / gt - 1.0).max())


@lru_cache(maxsize=256)
def fit_unit(alpha: float, X: float, M: int):
    """Fit x^(alpha-1) on [1, X] with M exponentials.  Returns (mu, w, err)."""
    xs = np.geomspace(1.0, X, 10 * M)
    g = xs ** (alpha - 1.0)
    xt = np.geomspace(1.0, X, 1500)
    gt = xt ** (alpha - 1.0)
    lnX = math.log(X)

    def trial(a, b):
        mu = np.exp(np.linspace(-lnX + a, b, M))
        w = _lsq(mu, xs, g)
        return _max_rel(mu, w, alpha, xt, gt), mu, w

    # coordinate search on the two ends of the log-grid of nodes
    a = -1.5
    best = None
    for bb in np.arange(1.4, 3.21, 0.2):
        r = trial(a, bb)
        if best is None or r[0] < best[0][0]:
            best = (r, a, bb)
    b = best[2]
    for aa in np.arange(-3.5, 0.51, 0.25):
        r = trial(aa, b)
        if r[0] < best[0][0]:
            best = (r, aa, b)
    a = best[1]
    for bb in np.arange(b - 0.3, b + 0.31, 0.1):
        r = trial(a, bb)
        if r[0] < best[0][0]:
            best = (r, a, bb)
    (err, mu, w), _, _ = best
    return mu, w, err


def braess_estimate(X: float, tol: float) -> int:
    return max(1, int(math.ceil(math.log(16.0 / tol) * math.log(8.0 * X) / math.pi ** 2)))


@lru_cache(maxsize=256)
def design_soe(alpha: float, tau_min: float, tau_max: float, tol: float,
               min_modes: int = 1, max_modes: int = 80) -> SOE:
    """Smallest-M SOE of tau^(alpha-1)/Gamma(alpha) on [tau_min, tau_max]
    with max relative error <= tol."""
    if not (0.0 < alpha < 1.0):
        raise ValueError("design_soe: need 0 < alpha < 1")
    with threadpool_limits(limits=1):         # small least-squares problems: one BLAS thread
        return _design_soe(alpha, tau_min, tau_max, tol, min_modes, max_modes)


def _design_soe(alpha, tau_min, tau_max, tol, min_modes, max_modes) -> SOE:
    X = tau_max / tau_min
    M = max(min_modes, braess_estimate(X, tol))
    mu, w, err = fit_unit(alpha, X, M)
    if err <= tol:
        while M > min_modes:
            mu2, w2, err2 = fit_unit(alpha, X, M - 1)
            if err2 > tol:
                break
            M, mu, w, err = M - 1, mu2, w2, err2
    else:
        while err > tol:
            M += 1
            if M > max_modes:
                raise ValueError(f"design_soe: tol {tol:g} not reached with {max_modes} modes")
            mu, w, err = fit_unit(alpha, X, M)
    scale = tau_min ** (alpha - 1.0) / math.gamma(alpha)
    lam = tuple(float(v) for v in mu / tau_min)
    weight = tuple(float(v) for v in w * scale)
    return SOE(alpha, tau_min, tau_max, lam, weight, err)

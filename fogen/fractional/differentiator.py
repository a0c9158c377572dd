"""Fixed-memory Caputo differentiator of a sampled signal (L1 scheme + SOE
history): scheme design, the Python twin of the C (templates/ref.*.j2,
same order of operations, so C and Python agree bit for bit) and the
full-memory L1 reference.

Problem.  Samples r_k = r(t_k), t_k = k h, arrive one at a time; output

    D^alpha r(t) = 1/Gamma(1-alpha) int_0^t (t-s)^(-alpha) r'(s) ds,   0 < alpha < 1

(Caputo, from t = 0) at every t_k, with memory that does not grow with k.

L1 scheme.  With r linear between samples, r' = delta_j / h on
[t_{j-1}, t_j], delta_j = r_j - r_{j-1}, the integral is exact:

    D_n = sum_{j=1}^{n} b_{n-j} delta_j,
    b_d = h^(-alpha)/Gamma(2-alpha) [(d+1)^(1-alpha) - d^(1-alpha)]      (weights.py).

Error O(h^(2-alpha)) for r in C^2 (exact for r linear).  At alpha = 1,
b_0 = 1/h, b_d = 0 (d >= 1): the backward difference, which is also what
alpha = 1 renders (first order, lags r' by h/2; a central difference would
need r_{n+1}).

Fixed memory.  Split the sum at lag K h:

    D_n = sum_{d=0}^{K-1} b_d delta_{n-d}  +  sum_{m=1}^{M} Z_m          (window + history)

and replace, on lags tau >= K h, the kernel k(tau) = tau^(-alpha)/Gamma(1-alpha)
= tau^(beta-1)/Gamma(beta), beta = 1-alpha, by sum_m W_m exp(-lambda_m tau)
(kernel.design_soe, relative error <= tol).  Then
Z_m = W_m e^{-lambda_m K h} int_0^{t_{n-K}} e^{-lambda_m (t_{n-K}-s)} r'(s) ds, and since
r' is constant on each step the update is exact:

    Z_m <- Z_m + (B_m delta_{n-K} - F_m Z_m),
    F_m = 1 - e^{-lambda_m h},   B_m = W_m e^{-lambda_m K h} F_m / (lambda_m h)

(mpmath, 40 digits).  The form with F_m instead of E_m = 1 - F_m keeps the
decay rate of slow modes (lambda_m h ~ 1e-7) exact in float as well.  A mode
that decays below 2^-126 (r constant after a step) is set to 0: subnormal
arithmetic costs ~20x per sample on x86 (measured), and the change is < 1e-37.  So the
only approximation relative to full-memory L1 is the kernel on lags >= K h:
|fixed - full| <= tol 1/Gamma(1-alpha) int_{Kh}^{t} tau^(-alpha) |r'(t-tau)| dtau
for t up to valid_horizon (past it beyond_horizon is set).

Start.  init(r0) stores r(0); the window starts at zero (delta_j = 0 for
j <= 0) and the modes at zero, so the same update serves every step.  A
constant r0 != 0 has zero Caputo derivative; there is no jump at t = 0 (pass
r(0) itself, not a pre-start value, or the first step sees a jump).
D^alpha r(0) = 0 for any r in C^1 (alpha < 1); step() is called from k = 1.

Jumps.  A jump J in (t_{k0-1}, t_{k0}] is seen as the ramp delta_{k0} = J: at
t_{k0} + m h the L1 term is J b_m, the exact derivative of that ramp, where
the jump itself has J (t - t0)^(-alpha)/Gamma(1-alpha) (singular at t0).  For
a jump on a sample (t0 = t_{k0}), m >= 1, the ratio to the exact value is
g(m) = m [(1 + 1/m)^(1-alpha) - 1]/(1-alpha) and (alternating series)

    -alpha/(2m) <= g(m) - 1 <= -alpha/(2m) + alpha(1+alpha)/(6 m^2),

i.e. the output after a jump is that of a jump half a step earlier, too
small by ~alpha/(2m) (relative).  At the jump sample itself the output is
J h^(-alpha)/Gamma(2-alpha) (finite).  A jump between samples cannot be
located from the samples; it is treated as one at t_{k0}.

Precision.  hist = double: C and twin agree bit for bit (no floating-point
contraction: -ffp-contract=off, gcc's default under -std=c99).  real = float
with hist = double: the double result rounded once.  hist = float: the twin
with np.float32 is bit-identical again; its distance from exact arithmetic
obeys a first-order rounding bound (tests: float_rounding_bound; measured at
3-7 % of it).  Float samples themselves carry |r| 2^-24 of quantisation, which
any differentiator amplifies: here by at most sum_j |coefficient of r_j| = 2 b_0
= 2 h^(-alpha)/Gamma(2-alpha) (1760 at alpha = 0.98, h = 1e-3), the dominant
float error for alpha near 1 and small h.

Memory per reference: K (window of differences) + M (modes) + 1 (last r)
values; alpha = 1: 1.  Tables (b, F, B: K + 2M values) are shared constants.
Work per sample: M (2 mul + 3 add) + K (mul + add) + 1 sub.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mpmath
import numpy as np

from fogen.fractional.kernel import SOEScheme, design_soe
from fogen.fractional.weights import l1_weights, table_l1_weights

__all__ = ["DifferentiatorScheme", "FixedMemoryDifferentiator", "design_differentiator",
           "differentiate", "l1_full_memory", "COUNTER_MAX"]

DEFAULT_WINDOW = 4
DEFAULT_MARGIN = 10.0
COUNTER_MAX = 2 ** 32 - 1          # the C sample counter (uint32_t k of <name>_ref)
MODE_FLUSH = 2.0 ** -126          # |Z_m| below this (the smallest normal float) is set to 0
HORIZON_STEPS_MAX = 4294967295    # the C macro <P>_REF_HORIZON_STEPS is clipped to fit the uint32_t counter


@dataclass(frozen=True)
class DifferentiatorScheme(SOEScheme):
    F: tuple[float, ...]            # 1 - exp(-lambda_m h)
    B: tuple[float, ...]            # mode gain of the difference leaving the window
    b: tuple[float, ...]            # L1 weights b_0..b_{K-1}

    @property
    def kernel_alpha(self) -> float:
        """The kernel tau^(-alpha)/Gamma(1-alpha) is the integrator's at 1 - alpha."""
        return 1.0 - self.alpha

    @property
    def memory_per_state(self) -> int:
        """Values one reference costs (window + modes + last r)."""
        if self.classical:
            return 1
        return self.K + self.M + 1


def l1_full_memory(alpha: float, h: float, r) -> np.ndarray:
    """Full-memory L1: D_n = sum_j b_{n-j} delta_j for n = 1..N from r_0..r_N
    (one dot product over the whole history per sample, as an online
    implementation without compression does).  Returns N values."""
    r = np.asarray(r, dtype=float)
    n = r.size - 1
    delta = np.diff(r)
    brev = l1_weights(alpha, h, n)[::-1].copy()      # brev[n-1-d] = b_d
    out = np.empty(n)
    for k in range(1, n + 1):
        out[k - 1] = np.dot(brev[n - k:], delta[:k])
    return out


def _mode_coefficients(lam, W, h, lag):
    """F, B for each mode (mpmath, 40 digits)."""
    F, B = [], []
    with mpmath.workdps(40):
        hh = mpmath.mpf(h)
        for l, w in zip(lam, W):
            l = mpmath.mpf(l)
            f = -mpmath.expm1(-l * hh)
            F.append(float(f))
            B.append(float(mpmath.mpf(w) * mpmath.exp(-l * mpmath.mpf(lag)) * f / (l * hh)))
    return tuple(F), tuple(B)


@lru_cache(maxsize=64)
def design_differentiator(alpha: float, h: float, horizon: float, tol: float = 1e-9,
                          window: int = DEFAULT_WINDOW,
                          margin: float = DEFAULT_MARGIN) -> DifferentiatorScheme:
    """Design the fixed-memory L1 differentiator for samples at period h.

    The kernel tau^(-alpha)/Gamma(1-alpha) is fitted (relative error <= tol)
    on [window h, margin horizon]; `valid_horizon` is where that stops
    holding (>= margin horizon) and the C reports passing it
    (beyond_horizon).  alpha = 1 gives the backward difference (no modes)."""
    alpha = float(alpha)
    h = float(h)
    horizon = float(horizon)
    if not (0.0 < alpha <= 1.0):
        raise ValueError("design_differentiator: need 0 < alpha <= 1")
    if not (h > 0.0 and horizon > 0.0 and tol > 0.0):
        raise ValueError("design_differentiator: need h > 0, horizon > 0, tol > 0")
    if alpha == 1.0:
        return DifferentiatorScheme(alpha=alpha, h=h, horizon=horizon, fit_horizon=horizon, tol=float(tol), K=1,
                                    M=0, lam=(), soe_weight=(), kernel_rel_err=0.0, valid_horizon=math.inf,
                                    horizon_steps=2 ** 64 - 1, F=(), B=(), b=(float(1.0 / h),))
    K = int(window)
    if K < 1:
        raise ValueError("design_differentiator: window must be >= 1")
    if margin < 1.0:
        raise ValueError("design_differentiator: margin must be >= 1")
    fit_T = max(float(margin) * horizon, 2.0 * K * h)
    soe = design_soe(1.0 - alpha, K * h, fit_T, tol)
    F, B = _mode_coefficients(soe.lam, soe.weight, h, K * h)
    valid = soe.valid_until(tol)
    hsteps = int(math.floor(valid / h * (1.0 + 1e-12)))
    return DifferentiatorScheme(alpha=alpha, h=h, horizon=horizon, fit_horizon=fit_T, tol=float(tol), K=K,
                                M=soe.modes, lam=soe.lam, soe_weight=soe.weight, kernel_rel_err=soe.max_rel_err,
                                valid_horizon=valid, horizon_steps=hsteps, F=F, B=B,
                                b=table_l1_weights(alpha, h, K))


class FixedMemoryDifferentiator:
    """Python twin of the generated C differentiator: init(r0), then
    step(r_k) -> D^alpha r(t_k) for k = 1, 2, ...  `dtype` is the history
    type (np.float64 = C hist double, np.float32 = C hist float); inputs are
    converted to it as the C casts them."""

    def __init__(self, scheme: DifferentiatorScheme, dtype=np.float64,
                 counter_max: int = COUNTER_MAX):
        self.s = scheme
        self.dt = np.dtype(dtype).type
        self.counter_max = int(counter_max)
        self.horizon_steps = min(scheme.horizon_steps, HORIZON_STEPS_MAX)
        dt = self.dt
        self.F = np.array(scheme.F, dtype=dt)
        self.B = np.array(scheme.B, dtype=dt)
        self.b = [dt(v) for v in scheme.b]
        self.tiny = dt(MODE_FLUSH)
        self.init(0.0)

    def init(self, r0) -> None:
        dt = self.dt
        self.k = 0
        self.pos = 0
        self.r_last = dt(r0)
        self.win = [dt(0)] * self.s.K
        self.z = np.zeros(self.s.M, dtype=dt)

    def step(self, r):
        """r = r(t_k); returns D^alpha r(t_k) (type dtype)."""
        dt = self.dt
        rk = dt(r)
        d = rk - self.r_last
        self.r_last = rk
        if self.k < self.counter_max:
            self.k += 1
        if self.s.classical:
            return self.b[0] * d
        K, pos = self.s.K, self.pos
        old = self.win[pos]                      # delta_{k-K}: leaves the window
        z = self.z + (self.B * old - self.F * self.z)
        self.z = np.where(np.abs(z) < self.tiny, dt(0), z)
        acc = dt(0) + np.cumsum(self.z)[-1]      # left to right, as the C loop
        self.win[pos] = d
        for j in range(1, K + 1):                # oldest (b_{K-1}) to newest (b_0)
            acc = acc + self.b[K - j] * self.win[(pos + j) % K]
        self.pos = (pos + 1) % K
        return acc

    def beyond_horizon(self) -> bool:
        return not self.s.classical and self.k > self.horizon_steps


def differentiate(scheme: DifferentiatorScheme, r, dtype=np.float64) -> np.ndarray:
    """Run the twin over samples r_0..r_N: D^alpha r at t_1..t_N (N values, float64)."""
    r = np.asarray(r, dtype=float)
    fd = FixedMemoryDifferentiator(scheme, dtype)
    fd.init(r[0])
    return np.array([float(fd.step(v)) for v in r[1:]])

"""Linear stability limits of the integrator and of the sampled (ZOH) loop.

Test equation D^a y = -lambda y, y(0) = 1, step h.  Every weight of the
schemes below is h^a times a number that depends on a only, so stability
depends on z = lambda h^a and a only (for the fixed-memory scheme also on
the kernel fit, i.e. on horizon/h and tol: the "SOE approximation").
The limit lambda* is the smallest z at which the run stops decaying.

PECE (product-trapezoidal, fogen's predictor, docs/integrator.md).  With
normalised weights c_0 = 1/Gamma(a+2), c_d (d >= 1) the uniform part is

    y^P_n = C_n - z c_0 y_{n-1},   y_n = (1 - z c_0) C_n + (z c_0)^2 y_{n-1},
    C_n   = 1 - z sum_{d>=1} c_d y_{n-d}                  (+ start-up terms),

so the solutions behave like xi^{-n} for the zeros xi of
Phi(xi) = 1 + z (1 - z c_0) Chat(xi) - (z c_0)^2 xi, Chat(xi) = sum_{d>=1} c_d xi^d
= (1-xi)^2 Li_{-a-1}(xi) / (xi Gamma(a+2)) - c_0.  Chat ~ (1-xi)^{-a} as
xi -> 1, and the boundary locus {z : Phi(e^{i theta}) = 0} meets the
positive real axis only there, at z = 1/c_0:

    lambda*_PECE = Gamma(2 + a)      (1.9108 at a = 0.95, 1.9636 at 0.98, 2 at a = 1).

At a = 1 fogen's PECE is Heun's method, |1 - z + z^2/2| <= 1 for z <= 2.

Sampled loop (ZOH).  Plant D^a x = u, controller u_k = -lambda x_k held on
[kh, (k+1)h).  x(t) = x_0 + I^a u(t) is exact for piecewise-constant u:

    x_n = x_0 - z sum_{j<n} b_{n-j} x_j,   b_k = (k^a - (k-1)^a)/Gamma(1+a)

(the explicit product-rectangle rule).  B(xi) = sum b_k xi^k
= (1-xi) Li_{-a}(xi)/Gamma(1+a); the locus z = -1/B(e^{i theta}) crosses the
positive real axis at theta = pi (a period-2 oscillation: chattering), where
B(-1) = -2 eta(-a)/Gamma(1+a), eta(s) = (1 - 2^{1-s}) zeta(s):

    lambda*_ZOH = Gamma(1 + a) / (2 eta(-a))   (1.8611 at a = 0.95, 1.9422 at 0.98, 2 at a = 1, -> 1 as a -> 0).

The run-based limits (`pece_stability_limit`, `zoh_stability_limit`) bisect
on long runs of the actual integrators and are the check of both formulas
(and the only way to get the limit of the fixed-memory scheme and of the
ZOH loop whose plant is integrated by the PECE on h/M).

Complex plane (`stability_boundary`).  For D^a y = lambda y with lambda h^a = -r e^{i psi}
(psi = pi - |arg lambda|, the angle from the negative real axis), the run decays for
r < R(psi). The continuous equation is stable for psi < pi (1 - a/2) (|arg lambda| > a pi/2,
Matignon), and R -> 0 at that edge: a lightly damped mode is destabilised by the smallest
phase lag. R(0) is lambda*. The boundary is measured by runs on a grid of psi (complex y as
two real components), for the ZOH loop and for the full-memory PECE (the fixed-memory
scheme is within its kernel tolerance of it), and cached per alpha.

Design rule for the sampled loop (docs/sampled_design.md): the fast mode of
the closed loop is x_n with gain k = k_0 + D_hat/eps, where
k_0 = -g du/dx_n at D_hat = 0 = c_1 + ... + c_n + sum_i theta_hat_{v,i}' d phi_{v,i}/d x_i
(c_1 + ... + c_n at zero estimates) and D_hat/eps is the slope of the robust
term at z_n = 0; the loop needs k h^a < lambda*_ZOH and is designed for
k h^a <= margin lambda* (margin 1/2).
"""

from __future__ import annotations

import functools
import math
from typing import Callable

import mpmath
import numpy as np

from dataclasses import dataclass

from fogen.fractional.fixed_memory import FixedMemoryIntegrator, design_scheme
from fogen.fractional.product_integration import FullMemoryPECE, online_convolution
from fogen.fractional.weights import explicit_rectangle_weights

DEFAULT_STEPS = 4096
DEFAULT_MARGIN = 0.5        # the sampled loop is designed for z <= margin * lambda*
_TRIALS = 24                # z values run side by side per multisection round
NOISE_FLOOR = 1e-10         # relative level below which a run has decayed into rounding noise


# -- closed forms --------------------------------------------------------------

def pece_limit_closed_form(alpha: float) -> float:
    """lambda*_PECE = Gamma(2 + alpha): full-memory product-trapezoidal PECE, infinite horizon
    (mpmath, rounded once: the design rules below feed emitted constants)."""
    _check_alpha(alpha)
    with mpmath.workdps(30):
        return float(mpmath.gamma(2 + mpmath.mpf(alpha)))


def zoh_limit_closed_form(alpha: float) -> float:
    """lambda*_ZOH = Gamma(1 + alpha) / (2 eta(-alpha)): exact plant, u held over each period."""
    _check_alpha(alpha)
    with mpmath.workdps(30):
        a = mpmath.mpf(alpha)
        eta = (1 - mpmath.mpf(2) ** (1 + a)) * mpmath.zeta(-a)
        return float(mpmath.gamma(1 + a) / (2 * eta))


# -- run-based limits -------------------------------------------------------------

def _check_alpha(alpha: float) -> None:
    if not (0.0 < alpha <= 1.0):
        raise ValueError("need 0 < alpha <= 1")


def grows(y: np.ndarray) -> np.ndarray:
    """Growth criterion on runs y (steps x trials), one flag per trial: True when a
    value is not finite, or max |y| over the last quarter exceeds max |y| over the
    second quarter and stands above the rounding floor (NOISE_FLOOR x max |y| over
    the first quarter).  A decaying (stable) run has a smaller envelope later; an
    unstable one grows exponentially.  Independent of the amplitude of y."""
    n = y.shape[0]
    with np.errstate(invalid="ignore", over="ignore"):
        first = np.max(np.abs(y[:n // 4]), axis=0)
        early = np.max(np.abs(y[n // 4:n // 2]), axis=0)
        late = np.max(np.abs(y[3 * n // 4:]), axis=0)
        finite = np.all(np.isfinite(y), axis=0)
        return ~finite | ((late > early) & (late > NOISE_FLOOR * first))


def limit_by_runs(unstable: Callable[[np.ndarray], np.ndarray], rtol: float = 1e-4,
                  z_max: float = 4.0, trials: int = _TRIALS) -> float:
    """Smallest z > 0 with unstable(z) True, to relative width rtol.

    `unstable` maps an array of z values to flags (one vectorised run per call).
    Multisection: each round runs `trials` points inside the bracket [lo, hi]
    (lo stable, hi unstable) and keeps the interval around the first unstable one.
    """
    lo, hi = 0.0, float(z_max)
    while not unstable(np.array([hi]))[0]:
        lo, hi = hi, 2.0 * hi
        if hi > 1e6:
            raise ValueError("limit_by_runs: no instability found up to z = 1e6")
    while hi - lo > rtol * hi:
        z = lo + (hi - lo) * np.arange(1, trials + 1) / (trials + 1)
        bad = np.flatnonzero(unstable(z))
        if bad.size == 0:
            lo = z[-1]
        else:
            i = bad[0]
            hi = z[i]
            lo = z[i - 1] if i > 0 else lo
    return 0.5 * (lo + hi)


def _run_pece(alpha: float, z: np.ndarray, memory: str, steps: int, h: float,
              horizon: float | None, tol: float, window: int) -> np.ndarray:
    lam = z / h ** alpha
    y0 = np.ones(z.size)
    with np.errstate(invalid="ignore", over="ignore"):
        if memory == "full":
            return FullMemoryPECE(alpha, h).solve(lambda t, y: -lam * y, y0, steps).y
        if memory != "fixed":
            raise ValueError("memory must be 'fixed' or 'full'")
        scheme = design_scheme(alpha, h, horizon or steps * h, tol, graded_startup=False, window=window)
    return fixed_memory_run(scheme, alpha, h, z, steps)


def fixed_memory_run(scheme, alpha: float, h: float, z: np.ndarray, steps: int) -> np.ndarray:
    """y_0..y_steps of D^a y = -(z/h^a) y, y(0) = 1, through a fixed-memory scheme stepped as
    the emitted PECE steps (plain start-up), one column per z."""
    lam = z / h ** alpha
    y = np.ones(z.size)
    it = FixedMemoryIntegrator(scheme, y, -lam * y, graded_startup=False)
    out = np.empty((steps + 1, z.size))
    out[0] = y
    with np.errstate(invalid="ignore", over="ignore"):
        for k in range(1, steps + 1):
            y = it.correct(-lam * it.predict())
            it.commit(y, -lam * y)
            out[k] = y
    return out


def pece_stability_limit(alpha: float, *, memory: str = "fixed", steps: int = DEFAULT_STEPS,
                         h: float = 1.0, horizon: float | None = None, tol: float = 1e-9,
                         window: int = 4, rtol: float = 1e-4) -> float:
    """lambda* of fogen's product-trapezoidal PECE: D^a y = -lambda y decays for
    lambda h^a < lambda*.  memory="fixed": the Python twin of the C integrator
    designed as design_scheme(alpha, h, horizon (default steps*h), tol, window), plain
    start-up as on the target); "full": exact weights over the whole history.
    Bisection on runs of `steps` steps; the resolution is limited by the run length
    (growth rates below ~1/steps per step are not seen)."""
    _check_alpha(alpha)
    return limit_by_runs(lambda z: grows(_run_pece(alpha, z, memory, steps, h, horizon, tol, window)),
                         rtol)


def _run_zoh(alpha: float, z: np.ndarray, substeps: int | None, steps: int, h: float,
             tol: float, jump: str = "auto") -> np.ndarray:
    lam = z / h ** alpha
    with np.errstate(invalid="ignore", over="ignore"):
        if substeps is None:
            # exact: x_n = 1 - lam sum_{j<n} b_{n-j} x_j, b = h^a/Gamma(1+a) (k^a - (k-1)^a)
            b = explicit_rectangle_weights(alpha, h, steps)
            x = online_convolution(steps + 1, z.size, [b], lambda u, acc: 1.0 - lam * acc[0])
            return x.T
        m = int(substeps)
        if m < 1:
            raise ValueError("substeps must be >= 1 (or None for the exact plant)")
        # plant integrated by the PECE on h/m.  The node at (k+1) h is corrected with the
        # held u_k; what it stores for the later targets is jump-dependent (see below).
        if jump == "auto":
            jump = "right" if alpha == 1.0 else "average"
        if jump not in ("average", "left", "right"):
            raise ValueError("jump must be 'auto', 'average', 'left' or 'right'")
        scheme = design_scheme(alpha, h / m, steps * h, tol, graded_startup=False)
        x = np.ones(z.size)
        u = -lam * x
        it = FixedMemoryIntegrator(scheme, x, u, graded_startup=False)
        out = np.empty((steps + 1, z.size))
        out[0] = x
        for k in range(1, steps + 1):
            for i in range(m):
                x = it.correct(u)
                if i < m - 1:
                    it.commit(x, u)
            u_next = -lam * x
            it.commit(x, {"left": u, "right": u_next, "average": 0.5 * (u + u_next)}[jump])
            u = u_next
            out[k] = x
        return out


def zoh_stability_limit(alpha: float, substeps: int | None = None, *, steps: int = DEFAULT_STEPS,
                        h: float = 1.0, tol: float = 1e-9, rtol: float = 1e-4,
                        jump: str = "auto") -> float:
    """lambda* of the sampled loop D^a x = u, u = -lambda x_k held on [kh, (k+1)h):
    stable for lambda h^a < lambda*.  substeps=None: exact plant (closed-form I^a of the
    held u; the limit is `zoh_limit_closed_form`); substeps=m: plant integrated by the
    fixed-memory PECE on h/m, as in a ZOH simulation.  `jump`: the f value a node at a sample
    instant stores for later targets (a product-trapezoid node holds one value, the held u
    jumps there): "left" = old u (smears the jump over a substep: the limit rises, by
    1/(1 - 1/m) at a = 1), "right" = new u (exact at a = 1, where only the next interval is
    still to come), "average" = their mean (within 0.03 % of the exact limit at m = 10 for
    a < 1); "auto" = right at a = 1, average otherwise.
    Bisection on runs of `steps` periods."""
    _check_alpha(alpha)
    return limit_by_runs(lambda z: grows(_run_zoh(alpha, z, substeps, steps, h, tol, jump)), rtol)


# -- design rules of the sampled loop -------------------------------------------------

@functools.lru_cache(maxsize=64)
def sampled_limit(alpha: float) -> float:
    """The limit the sampled controller must respect: the smaller of lambda*_ZOH (the
    target: plant continuous, u held) and lambda*_PECE (the joint simulation). Kept per
    process (30-digit zeta and gamma: the boundary layer's rule asks for it at every model build)."""
    return min(zoh_limit_closed_form(alpha), pece_limit_closed_form(alpha))


@functools.lru_cache(maxsize=256)
def _h_alpha(h: float, alpha: float) -> float:
    """h^alpha from mpmath, rounded once (the C library's pow has CPU-dependent variants)."""
    with mpmath.workdps(30):
        return float(mpmath.mpf(h) ** mpmath.mpf(alpha))


def loop_gain_product(alpha: float, h: float, k0: float, D_max: float, eps_inf: float) -> float:
    """z of the fast mode at z_n = 0: (k0 + D_max/eps_inf) h^alpha."""
    return (k0 + D_max / eps_inf) * _h_alpha(h, alpha)


def robust_slope_bound(alpha: float, h: float, k0: float, margin: float = DEFAULT_MARGIN) -> float:
    """s_max = (margin lambda* - k0 h^a) / h^a: the largest slope D_hat/eps of the robust
    term at z_n = 0 that keeps the fast mode at (k0 + s) h^a <= margin lambda*.
    Raises ValueError when k0 h^a >= margin lambda* (h too long for the gains c_i)."""
    ha = _h_alpha(h, alpha)
    room = margin * sampled_limit(alpha) - k0 * ha
    if not room > 0.0:
        raise ValueError(f"k0 h^alpha = {k0 * ha:.3g} leaves no room below "
                         f"{margin:g} lambda* = {margin * sampled_limit(alpha):.3g}: shorten h or lower c_i")
    return room / ha


def auto_boundary_layer(alpha: float, h: float, D_max: float, k0: float,
                        margin: float = DEFAULT_MARGIN) -> float:
    """eps_inf = D_max / s_max = D_max h^a / (margin lambda* - k0 h^a): the smallest floor of
    eps(t) that keeps the fast mode at (k0 + D_max/eps_inf) h^a = margin lambda*.
    (With the current D_hat in place of D_max it is the adaptive layer eps >= D_hat/s_max.)"""
    return D_max / robust_slope_bound(alpha, h, k0, margin)


def onset_time(alpha: float, h: float, D_hat: float, decay: float, k0: float = 0.0,
               limit: float | None = None) -> float:
    """Predicted loss of stability with the paper's eps(t) = exp(-decay t): the t at which
    (k0 + D_hat e^{decay t}) h^alpha reaches lambda* (default `sampled_limit`).
    0 if it is already exceeded at t = 0, inf if D_hat <= 0."""
    lim = sampled_limit(alpha) if limit is None else limit
    if D_hat <= 0.0:
        return math.inf
    room = lim - k0 * h ** alpha
    if room <= 0.0:
        return 0.0
    return max(0.0, math.log(room / (D_hat * h ** alpha)) / decay)


# -- the stability region in the complex plane ------------------------------------------

BOUNDARY_FRACTIONS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 0.995)   # of the sector
BOUNDARY_STEPS = 2048
BOUNDARY_RTOL = 1e-3
BOUNDARY_FORMAT = 1


@dataclass(frozen=True)
class StabilityBoundary:
    """R(psi) of one scheme at one alpha: D^a y = lambda y with lambda h^a = -r e^{+-i psi} decays
    for r < R(psi), measured on a grid of psi from 0 (the negative real axis) to just inside the
    sector edge pi (1 - a/2) (BOUNDARY_FRACTIONS)."""

    alpha: float
    kind: str                        # "zoh" | "pece"
    psi: tuple[float, ...]
    radius: tuple[float, ...]

    @property
    def edge(self) -> float:
        """pi (1 - a/2): beyond it the continuous mode itself grows."""
        return math.pi * (1.0 - self.alpha / 2.0)

    def radius_at(self, psi) -> np.ndarray:
        """R at each psi: linear between the grid angles, and from the last one (just inside the
        edge) down to 0 at the edge; 0 beyond."""
        psi = np.abs(np.asarray(psi, dtype=float))
        return np.interp(psi, (*self.psi, self.edge), (*self.radius, 0.0), right=0.0)


def _complex_runs(kind: str, alpha: float, w: np.ndarray, steps: int) -> np.ndarray:
    """|y_0..y_steps| (steps+1 x trials) of D^a y = lambda y, y(0) = 1, lambda h^a = w (complex,
    one trial each), h = 1: "zoh" the exact plant with lambda y_k held, "pece" the full-memory
    product-trapezoidal PECE. Complex y as two real components [Re; Im]."""
    T = w.size
    wr, wi = w.real, w.imag
    with np.errstate(invalid="ignore", over="ignore"):
        if kind == "zoh":
            b = explicit_rectangle_weights(alpha, 1.0, steps)

            def step(u, accs):
                a, c = accs[0][:T], accs[0][T:]
                return np.concatenate([1.0 + (wr * a - wi * c), wr * c + wi * a])

            y = online_convolution(steps + 1, 2 * T, [b], step).T
        elif kind == "pece":
            def f(t, y):
                a, c = y[:T], y[T:]
                return np.concatenate([wr * a - wi * c, wr * c + wi * a])

            y = FullMemoryPECE(alpha, 1.0).solve(f, np.concatenate([np.ones(T), np.zeros(T)]), steps).y
        else:
            raise ValueError("kind must be 'zoh' or 'pece'")
        return np.hypot(y[:, :T], y[:, T:])


def _measure_boundary(alpha: float, kind: str, steps: int, rtol: float) -> StabilityBoundary:
    """Multisection on r along every ray at once (one batched run per round): each round runs
    _TRIALS radii per ray inside its bracket [lo, hi] (lo stable, hi unstable)."""
    edge = math.pi * (1.0 - alpha / 2.0)
    psi = np.array([edge * f for f in BOUNDARY_FRACTIONS])
    direction = -np.exp(1j * psi)
    lo, hi = np.zeros(psi.size), np.full(psi.size, 4.0)
    while True:                                    # every hi unstable (grow the bracket where not)
        bad = grows(_complex_runs(kind, alpha, hi * direction, steps))
        if bad.all():
            break
        lo, hi = np.where(bad, lo, hi), np.where(bad, hi, 2.0 * hi)
        if hi.max() > 1e6:
            raise ValueError("stability_boundary: no instability found up to |z| = 1e6")
    frac = np.arange(1, _TRIALS + 1) / (_TRIALS + 1)
    while np.any(hi - lo > rtol * hi):
        r = lo[:, None] + (hi - lo)[:, None] * frac[None, :]          # rays x trials
        bad = grows(_complex_runs(kind, alpha, (r * direction[:, None]).ravel(), steps)).reshape(r.shape)
        for k in range(psi.size):
            hits = np.flatnonzero(bad[k])
            if hits.size == 0:
                lo[k] = r[k, -1]
            else:
                i = hits[0]
                hi[k], lo[k] = r[k, i], (r[k, i - 1] if i > 0 else lo[k])
    radius = 0.5 * (lo + hi)
    return StabilityBoundary(float(alpha), kind, tuple(float(p) for p in psi), tuple(float(v) for v in radius))


def stability_boundary(alpha: float, kind: str, steps: int = BOUNDARY_STEPS,
                       rtol: float = BOUNDARY_RTOL) -> StabilityBoundary:
    """The measured boundary (above), through the disk cache (a few seconds cold)."""
    from fogen.fractional.scheme_cache import json_entry_path, load_json, source_hash, store_json

    _check_alpha(alpha)
    key = {"format": BOUNDARY_FORMAT, "source": source_hash(), "alpha": float(alpha).hex(), "kind": kind,
           "steps": int(steps), "rtol": float(rtol).hex(), "fractions": [float(f).hex() for f in BOUNDARY_FRACTIONS]}
    path = json_entry_path("stability", key)
    plain = load_json(path, key)
    if plain is not None:
        return StabilityBoundary(plain["alpha"], plain["kind"], tuple(plain["psi"]), tuple(plain["radius"]))
    found = _measure_boundary(float(alpha), kind, int(steps), float(rtol))
    store_json(path, key, {"alpha": found.alpha, "kind": found.kind, "psi": list(found.psi),
                           "radius": list(found.radius)})
    return found

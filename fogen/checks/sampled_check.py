"""The sampled-data check of `fogen verify` (docs/method.md#sampled-data-check).

lambda*, the stability limit of the sampled loop on D^a y = -lambda y at the spec's alpha and
h, by bisection on runs through the zero-order hold and through the emitted integrator
(fogen.fractional.stability). With a bounded robust term (a boundary layer or atan10, and
D_max) the loop is then checked over the operating region by the frozen Jacobian of the
sampled loop (fogen.checks.loop_jacobian): every mode at every point of the region must stay
inside SAMPLED_MARGIN times the stability region of the scheme in the complex plane; FAIL
with the worst point and the largest scaling of the region that passes. For the paper's
eps(t) -> 0 the check WARNs with the predicted onset t*.
"""

from __future__ import annotations

import math
from functools import lru_cache

from fogen.checks.loop_jacobian import region_verdict
from fogen.checks.results import SampledCheck
from fogen.design.derive import Derivation
from fogen.fractional import stability
from fogen.fractional.fixed_memory import design_scheme

SAMPLED_MARGIN = 0.5            # the sampled loop must keep its fast mode below SAMPLED_MARGIN lambda*
SAMPLED_STEPS = 2048            # length of the stability runs (periods)
SAMPLED_RTOL = 1e-4             # resolution of the bisection on lambda*


@lru_cache(maxsize=32)
def sampled_limits(alpha, h: float, horizon: float, tol: float,
                   steps: int = SAMPLED_STEPS) -> tuple[float, float]:
    """(lambda*_ZOH, lambda*_PECE) by bisection on runs of D^a y = -lambda y (fogen.fractional.stability):
    the sampled loop with the exact plant and u held over each period, and the emitted controller
    integrator (the scheme emit designs for alpha, h, horizon, tol, with the same arguments, so
    design_scheme's cache serves it; plain start-up, as the target starts it), stepped as
    `<name>_step` steps it. Both depend on lambda h^alpha only."""
    scheme = design_scheme(alpha, h, horizon, tol, graded_startup=True)
    steps = int(min(steps, scheme.horizon_steps))
    alpha, h = float(alpha), float(h)

    zoh = stability.zoh_stability_limit(alpha, steps=steps, rtol=SAMPLED_RTOL)
    pece = stability.limit_by_runs(lambda z: stability.grows(stability.fixed_memory_run(scheme, alpha, h, z, steps)),
                                   SAMPLED_RTOL)
    return zoh, pece


def check_sampled(ctrl: Derivation) -> SampledCheck:
    """The sampled-data check (docs/method.md#sampled-data-check). The fast mode of the loop at
    z_n = 0 is D^a z_n = -(k0 + slope) z_n, k0 = c_1 + ... + c_n (-du/dx_n at zero estimates),
    slope = D_hat/eps for sg (10 D_hat for atan10); sampled at h it is stable for
    (k0 + slope) h^alpha < lambda*. With a boundary layer and D_max the slope is at most
    D_max/eps_inf: FAIL unless (k0 + D_max/eps_inf) h^alpha <= lambda*/2. The paper's
    eps(t) -> 0: WARN with the predicted onset t*. With runtime gains: at the default gains
    (set_gains does not re-check the rule; docs/method.md#runtime-gains)."""
    runtime = ctrl.model.runtime_gains
    m = ctrl.model.constant()
    name = "sampled-data stability (docs/method.md#sampled-data-check)" + (", at the default gains" if runtime else "")
    if m.h is None:
        return SampledCheck(name, 0, 0.0, 0.0, "", status="skip",
                            message="no sampling period (integrator.h or simulation.h)")
    alpha, h = float(m.alpha), float(m.h)
    zoh, pece = sampled_limits(m.alpha, m.h, m.horizon, m.tol)
    lam = min(zoh, pece)
    ha = h ** alpha
    k0 = float(sum(m.c))
    limits = (f"lambda* = {lam:.4f} (zero-order hold {zoh:.4f}, emitted PECE {pece:.4f}; "
              f"alpha = {alpha:g}, h = {h:g}), k0 = c_1+...+c_n = {k0:g}")
    per_D = {"sg": None, "atan10": 10.0, "sign": math.inf}[m.robust]   # slope per unit D_hat, None: 1/eps
    eps_inf = float(m.eps_min)
    D_max = None if m.D_max is None else float(m.D_max)

    def result(status: str, text: str, gain: float = math.nan) -> SampledCheck:
        return SampledCheck(name, 0, gain, SAMPLED_MARGIN * lam, "", status=status, message=f"{limits}; {text}")

    if per_D == math.inf:
        return result("WARN", "robust term sign: its slope at z_n = 0 is infinite, the sampled loop "
                              "chatters at every h (docs/method.md#robust-term-variants)")
    slope_per_D = per_D if per_D is not None else (1.0 / eps_inf if eps_inf > 0 else None)
    if slope_per_D is None:
        # the paper's eps(t) = exp(-a t) -> 0: the slope D_hat e^{a t} grows without bound
        a = float(m.a)
        D0 = float(m.simulation.est0[m.estimates.index(next(e for e in m.estimates if e.symbol == m.D_hat))]) \
            if m.simulation is not None else 0.0
        cases = [(D0 if D0 > 0 else 1.0, f"D_hat = D_hat(0) = {D0:g}" if D0 > 0 else "D_hat = 1 (D_hat(0) = 0)")]
        if D_max is not None:
            cases.append((D_max, f"D_hat = D_max = {D_max:g}"))
        onsets = ", ".join(f"{stability.onset_time(alpha, h, D, a, k0, limit=lam):.3g} s for {label}"
                           for D, label in cases)
        return result("WARN", "eps(t) = exp(-a t) -> 0: the fast-mode gain (k0 + D_hat/eps(t)) h^alpha passes "
                              "lambda* at t* = ln((lambda* - k0 h^alpha)/(D_hat h^alpha))/a: "
                              f"{onsets}; the paper's law never lets D_hat fall below D_hat(0), and each doubling "
                              f"of D_hat brings t* forward by ln(2)/a = {math.log(2) / a:.3g} s; from then on the "
                              "sampled loop chatters and can diverge (docs/method.md#chattering); "
                              "design.boundary_layer with D_max bounds the gain")
    kind = "boundary layer" if per_D is None else f"robust term {m.robust}"
    if D_max is None:
        D_half = (SAMPLED_MARGIN * lam - k0 * ha) / (ha * slope_per_D)
        D_full = (lam - k0 * ha) / (ha * slope_per_D)
        return result("WARN", f"{kind} without D_max: D_hat is not bounded, and the fast mode passes lambda*/2 "
                              f"once D_hat > {D_half:.4g} and lambda* once D_hat > {D_full:.4g}; give design.D_max")
    verdict = region_verdict(ctrl, SAMPLED_MARGIN)
    status = "ok" if verdict.worst <= SAMPLED_MARGIN else "FAIL"
    return SampledCheck(name, verdict.points, verdict.worst, SAMPLED_MARGIN, str(verdict.point), status=status,
                        message=f"{limits}; {kind}, D_max = {D_max:g}: {verdict.describe(SAMPLED_MARGIN)}")

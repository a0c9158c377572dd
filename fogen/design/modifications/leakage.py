"""Leakage of the adaptive laws (docs/method.md#leakage).

    D^a th_{v,i} = Gamma_i (phi_{v,i} e_i - sigma_theta w_i th_{v,i})
    D^a rho_{i-1} = lambda_{i-1} (e_i - sigma_rho w_i rho_{i-1})
    D^a D_hat = eta (e_n s(z_n) - sigma_D w_n D_hat)
    w_i = 1 (sigma-modification) or |z_i| (e-modification), z_i the error that drives the law.

Its rule is a bound: a sigma-modification rate the controller's integrator cannot hold at h is
refused (`problem`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import sympy as sp

from fogen.design.modifications.base import GainMaker, Modification
from fogen.frontend.schema import _num
from fogen.frontend.spec import located_error

if TYPE_CHECKING:
    from fogen.design.model import PlantModel
    from fogen.frontend.schema import DesignSpec
    from fogen.frontend.spec import PlantSpec

SIGMAS = ("theta", "rho", "D")      # the laws a leakage rate sigma_<key> acts on, in layout order


class Leakage(Modification):
    kind = "leakage"
    spec_keys = ("design.leakage.sigma_theta", "design.leakage.sigma_rho", "design.leakage.sigma_D",
                 "design.leakage.kind")
    anchor = "docs/method.md#leakage"
    gain_fields = ("sigma_theta", "sigma_rho", "sigma_D")

    @classmethod
    def fields(cls, spec: PlantSpec) -> dict[str, Any]:
        found = problem(spec.alpha, spec.integrator.h if spec.integrator else None, spec.design)
        if found is not None:
            raise located_error(spec, *found)
        leak = spec.design.leakage
        return dict(sigma_theta=leak.sigma_theta, sigma_rho=leak.sigma_rho, sigma_D=leak.sigma_D,
                    leakage_kind=leak.kind)

    @classmethod
    def active(cls, m: PlantModel) -> bool:
        return any(s > 0 for s in (m.sigma_theta, m.sigma_rho, m.sigma_D))

    @staticmethod
    def weight(kind: str, z: sp.Expr) -> sp.Expr:
        """w of the leakage term -sigma w est: 1 (sigma-modification) or |z| (e-modification)."""
        return sp.Integer(1) if kind == "sigma" else sp.Abs(z)

    @staticmethod
    def weight_value(kind: str, z: float) -> float:
        return 1.0 if kind == "sigma" else abs(z)

    @classmethod
    def runtime_gains(cls, m: PlantModel, gain: GainMaker) -> dict[str, Any]:
        out = {}
        for key, value, used in (("theta", m.sigma_theta, True), ("rho", m.sigma_rho, m.n > 1),
                                 ("D", m.sigma_D, True)):
            if value > 0 and used:
                out[f"sigma_{key}"] = gain(f"sigma_{key}", value, f"sigma_{key} > 0: leakage rate",
                                           latex=rf"\sigma_{{\{key}}}" if key != "D" else r"\sigma_{D}")
        return out

    @classmethod
    def show(cls, m: PlantModel) -> list[str]:
        sigmas = [(k, v) for k, v in zip(SIGMAS, (m.sigma_theta, m.sigma_rho, m.sigma_D)) if v > 0]
        if not sigmas:
            return []
        kind = "sigma-modification (w = 1)" if m.leakage_kind == "sigma" else "e-modification (w = |z_i|)"
        return [f"# leakage {kind}: " + ", ".join(f"sigma_{k} = {float(v):g}" for k, v in sigmas)]


def problem(alpha, h, design: DesignSpec) -> tuple[str, str] | None:
    """(key, one-line message) when a leakage rate of the sigma-modification makes the loop
    meaningless at the sampling period h, else None (also without h: no step is emitted).

    With w = 1 each leaky law holds the linear mode D^a est = -sigma k est, k = lambda_max(Gamma_i)
    (sigma_theta), lambda_i (sigma_rho) or eta (sigma_D), integrated by the controller's own PECE
    every h. That mode is stable only for sigma k h^a < lambda*_PECE = Gamma(2 + a)
    (fogen.fractional.stability): beyond it the leakage, meant to keep the estimates bounded,
    makes them grow by itself until the loop diverges or every step returns ERR_NONFINITE.
    The e-modification's rate sigma |z_i| k depends on the error: no bound here."""
    leak = design.leakage
    if h is None or leak.kind != "sigma" or not leak.active:
        return None
    import numpy as np

    from fogen.fractional.stability import pece_limit_closed_form

    limit = pece_limit_closed_form(float(alpha))
    ha = float(h) ** float(alpha)
    laws = (("sigma_theta", leak.sigma_theta, "lambda_max(Gamma_i)",
             max(float(np.linalg.eigvalsh(np.array(g.tolist(), dtype=float)).max()) for g in design.Gamma)),
            ("sigma_rho", leak.sigma_rho, "max lambda_i", max((float(v) for v in design.lam), default=0.0)),
            ("sigma_D", leak.sigma_D, "eta", float(design.eta)))
    for key, sigma, label, gain in laws:
        z = float(sigma) * gain * ha
        if sigma > 0 and gain > 0 and not z < limit:
            return f"design.leakage.{key}", (
                f"{key} {label} h^alpha = {_num(sigma)} x {gain:.4g} x {ha:.4g} = {z:.4g} is not below "
                f"lambda* = Gamma(2 + alpha) = {limit:.4f}, the stability limit of the controller's integrator: "
                f"the leakage by itself makes the estimates grow without bound (the loop diverges, or every "
                f"step returns ERR_NONFINITE); at h = {_num(h)} {key} must be below {limit / (gain * ha):.4g} "
                "(docs/method.md#leakage)")
    return None

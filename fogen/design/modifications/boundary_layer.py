"""The boundary layer (docs/method.md#boundary-layer, #noise-aware-boundary-layer, #epsilon-floor).

    eps(t) = max(exp(-a t), eps_inf)                  fixed or auto (also the plain eps_min floor)
    eps(t) = max(exp(-a t), eps_inf D_bar / D_max)    adaptive

The rule of auto and adaptive: eps_inf = D_max h^a / (mu lambda* - k0 h^a), k0 = c_1 + ... + c_n,
rounded up to AUTO_LAYER_DIGITS digits (fogen.fractional.stability.auto_boundary_layer); with
measurement noise at least D_max / s_noise (noise_rules.noise_slope).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import sympy as sp

from fogen.design.modifications.base import GainMaker, Literal, Modification
from fogen.design.modifications.noise_rules import noise_slope
from fogen.frontend.noise import noise_std
from fogen.frontend.schema import AUTO_LAYER_DIGITS, LAYER_RULES, round_up
from fogen.frontend.spec import located_error

if TYPE_CHECKING:
    from fogen.design.model import PlantModel
    from fogen.frontend.spec import PlantSpec


class BoundaryLayer(Modification):
    kind = "boundary_layer"
    spec_keys = ("design.boundary_layer", "design.eps_min", "design.preset")
    anchor = "docs/method.md#boundary-layer"
    gain_fields = ("eps_min",)

    @classmethod
    def fields(cls, spec: PlantSpec) -> dict[str, Any]:
        d = spec.design
        rule = d.boundary_layer
        if rule not in LAYER_RULES or d.eps_min > 0:     # a number (a DesignSpec made in code may give one)
            return dict(boundary_layer=rule, eps_min=d.eps_min)
        return dict(boundary_layer=rule, eps_min=round_up(cls.rule(spec), AUTO_LAYER_DIGITS))

    @classmethod
    def rule(cls, spec: PlantSpec) -> float:
        """eps_inf of boundary_layer: auto | adaptive, before rounding; the sampling period h is the
        integrator's."""
        from fogen.fractional.stability import auto_boundary_layer

        d = spec.design
        key = "design.boundary_layer"
        if spec.integrator is None:
            raise located_error(spec, key, f"boundary_layer: {d.boundary_layer} needs the sampling period: "
                                          "give integrator.h (or simulation.h)")
        h = spec.integrator.h
        try:
            eps_inf = auto_boundary_layer(float(spec.alpha), float(h), float(d.D_max), float(sum(d.c)))
        except ValueError as exc:
            raise located_error(spec, key, f"boundary_layer: {d.boundary_layer} at h = {h}: {exc}") from None
        std = noise_std(spec.simulation)
        if std is not None:
            eps_inf = max(eps_inf, float(d.D_max) / noise_slope(d.c, std, float(d.D_max)))
        return eps_inf

    @classmethod
    def active(cls, m: PlantModel) -> bool:
        return m.eps_min > 0

    @staticmethod
    def epsilon(m: PlantModel, D_used: sp.Expr) -> sp.Expr:
        """eps(t) of the robust term (before the DAG names it)."""
        eps = sp.exp(-m.a * m.t)
        if m.boundary_layer == "adaptive":      # eps >= D_bar / s_max, s_max = D_max / eps_inf
            return sp.Max(eps, m.eps_min * D_used / m.D_max)
        if m.eps_min > 0:
            return sp.Max(eps, m.eps_min)
        return eps

    @staticmethod
    def epsilon_value(rule: str | None, a: float, eps_inf: float, D_max: float | None, t: float,
                      D_bar: float) -> float:
        """eps(t) in floating point, from the parameters (verify's independent value)."""
        if rule == "adaptive":
            return max(math.exp(-a * t), eps_inf * D_bar / D_max)
        return max(math.exp(-a * t), eps_inf)

    @classmethod
    def runtime_gains(cls, m: PlantModel, gain: GainMaker) -> dict[str, Any]:
        if m.eps_min > 0:
            return dict(eps_min=gain("eps_inf", m.eps_min, "eps_inf > 0: the floor of eps (boundary layer)",
                                     latex=r"\epsilon_{\infty}"))
        return {}

    @classmethod
    def show(cls, m: PlantModel) -> list[str]:
        if m.boundary_layer is not None:
            floor = "eps_inf D_bar/D_max" if m.boundary_layer == "adaptive" else "eps_inf"
            return [f"# boundary layer: eps = max(exp(-a t), {floor}), eps_inf = {float(m.eps_min):g} "
                    f"({m.boundary_layer})"]
        if m.eps_min > 0:
            return [f"# epsilon floor eps_min = {float(m.eps_min):g} (docs/method.md#epsilon-floor)"]
        return []

    @classmethod
    def c_constants(cls, m: PlantModel, lit: Literal) -> list[tuple[str, str, str]]:
        return [("eps_min", lit(float(m.eps_min)), "eps floor; 0: the paper")]

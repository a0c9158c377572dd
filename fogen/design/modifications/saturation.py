"""Actuator limits (docs/method.md#actuator-limits).

    u = sat(v) = min(max(v, -u_max), u_max)                         clip and auxiliary
    zbar_n = z_n - chi,  D^a chi = -c_chi chi + g (sat(v) - v)        auxiliary (anti-windup)

With auxiliary, step n works on zbar_n: its laws integrate what the actuator delivered, and the
control law gains c_n (z_n - zbar_n) - c_chi chi; c_chi = design.aux_gain (default c_n).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import sympy as sp

from fogen.design.modifications.base import Modification, saturate

if TYPE_CHECKING:
    from fogen.design.model import PlantModel
    from fogen.frontend.spec import PlantSpec


class Saturation(Modification):
    kind = "saturation"
    spec_keys = ("actuator.u_max", "actuator.rate_max", "design.saturation", "design.aux_gain")
    anchor = "docs/method.md#actuator-limits"

    @classmethod
    def fields(cls, spec: PlantSpec) -> dict[str, Any]:
        d, actuator = spec.design, spec.actuator
        auxiliary = d.saturation == "auxiliary"
        return dict(u_max=actuator.u_max if actuator is not None else None,
                    rate_max=actuator.rate_max if actuator is not None else None,
                    saturation=d.saturation,
                    aux_gain=(d.aux_gain if d.aux_gain is not None else d.c[-1]) if auxiliary else None,
                    chi=sp.Symbol("chi", real=True) if auxiliary else None)

    @classmethod
    def active(cls, m: PlantModel) -> bool:
        return m.saturation is not None

    @staticmethod
    def limited(m: PlantModel, v: sp.Expr) -> sp.Expr:
        """sat(v), the u the actuator delivers."""
        return saturate(v, -m.u_max, m.u_max)

    @staticmethod
    def corrected_core(m: PlantModel, core: sp.Expr, z_n: sp.Expr, zbar_n: sp.Expr) -> sp.Expr:
        """Step n's control law on zbar_n: core + c_n (z_n - zbar_n) - c_chi chi."""
        return core + m.c[m.n - 1] * (z_n - zbar_n) - m.aux_gain * m.chi

    @staticmethod
    def auxiliary_law(m: PlantModel, u: sp.Expr, v: sp.Expr) -> sp.Expr:
        """D^a chi = -c_chi chi + g (sat(v) - v): what the actuator did not deliver."""
        return -m.aux_gain * m.chi + m.g * (u - v)

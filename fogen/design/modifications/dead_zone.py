"""The dead zone of the z_n-driven laws (docs/method.md#dead-zone).

    e_n = z_Delta = z_n - w sat(z_n / w) = z_n - min(max(z_n, -w), w),   0 for |z_n| <= w

w = eps(t) (dead_zone: true), or with dead_zone: auto a fixed width of DEAD_ZONE_SIGMAS std of the
measurement noise on z_n (noise_rules.noise_on_zn), rounded up to AUTO_LAYER_DIGITS digits.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import sympy as sp

from fogen.design.modifications.base import GainMaker, Literal, Modification, saturate
from fogen.design.modifications.noise_rules import DEAD_ZONE_SIGMAS, noise_on_zn
from fogen.frontend.noise import noise_std
from fogen.frontend.schema import AUTO_LAYER_DIGITS, round_up
from fogen.frontend.spec import located_error

if TYPE_CHECKING:
    from fogen.design.model import PlantModel
    from fogen.frontend.spec import PlantSpec


class DeadZone(Modification):
    kind = "dead_zone"
    spec_keys = ("design.dead_zone", "simulation.noise.std")
    anchor = "docs/method.md#dead-zone"
    gain_fields = ("dead_zone_width",)

    @classmethod
    def fields(cls, spec: PlantSpec) -> dict[str, Any]:
        if spec.design.dead_zone != "auto":
            return dict(dead_zone=spec.design.dead_zone, dead_zone_width=None)
        std = noise_std(spec.simulation)
        if std is None:
            raise located_error(spec, "design.dead_zone",
                               "dead_zone: auto sizes the zone from the measurement noise: give "
                               "simulation.noise.std (> 0), or dead_zone: true (the boundary layer's width)")
        width = round_up(DEAD_ZONE_SIGMAS * noise_on_zn(spec.design.c, std), AUTO_LAYER_DIGITS)
        return dict(dead_zone=True, dead_zone_width=width)

    @classmethod
    def active(cls, m: PlantModel) -> bool:
        return m.dead_zone

    @staticmethod
    def error(z: sp.Expr, width: sp.Expr) -> sp.Expr:
        """z_Delta = z - width sat(z/width), written without the division by the width."""
        return z - saturate(z, -width, width)

    @staticmethod
    def error_value(on: bool, width: float | None, z_n: float, eps: float) -> float:
        """e_n in floating point: z_n, or z_Delta with the zone's width (eps without its own)."""
        w = eps if width is None else width
        return z_n - min(max(z_n, -w), w) if on else z_n

    @classmethod
    def runtime_gains(cls, m: PlantModel, gain: GainMaker) -> dict[str, Any]:
        if m.dead_zone_width is None:
            return {}
        return dict(dead_zone_width=gain("dead_zone", m.dead_zone_width,
                                         "dead_zone > 0: the half-width of the dead zone on z_n", latex=r"\delta"))

    @classmethod
    def show(cls, m: PlantModel) -> list[str]:
        if not m.dead_zone:
            return []
        w = "eps" if m.dead_zone_width is None else f"{float(m.dead_zone_width):g}"
        return [f"# dead zone: the z_n-driven laws use z_dz = z_n - min(max(z_n, -{w}), {w})"
                + (" (auto: from the measurement noise)" if m.dead_zone_width is not None else "")]

    @classmethod
    def c_constants(cls, m: PlantModel, lit: Literal) -> list[tuple[str, str, str]]:
        if m.dead_zone_width is None:
            return []
        return [("dead_zone", lit(float(m.dead_zone_width)), "the z_n-driven laws stop for |z_n| <= dead_zone")]

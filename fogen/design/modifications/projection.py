"""The projection of D_hat onto [0, D_max] (docs/method.md#d-max-projection).

    D_bar = min(max(D_hat, 0), D_max)                 the value u uses
    D^a D_hat = f - U(D_hat - D_max) max(f, 0)        the law f with its positive part off at D_max
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import sympy as sp

from fogen.design.modifications.base import GainMaker, Literal, Modification, saturate

if TYPE_CHECKING:
    from fogen.design.model import PlantModel
    from fogen.frontend.spec import PlantSpec


class Projection(Modification):
    kind = "D_max"
    spec_keys = ("design.D_max",)
    anchor = "docs/method.md#d-max-projection"
    gain_fields = ("D_max",)

    @classmethod
    def fields(cls, spec: PlantSpec) -> dict[str, Any]:
        return dict(D_max=spec.design.D_max)

    @classmethod
    def active(cls, m: PlantModel) -> bool:
        return m.D_max is not None

    @staticmethod
    def clamped(m: PlantModel) -> sp.Expr:
        """D_bar, the D_hat that u uses (before the DAG names it)."""
        return saturate(m.D_hat, 0, m.D_max)

    @staticmethod
    def clamped_value(D_max: float | None, D_hat: float) -> float:
        return D_hat if D_max is None else min(max(D_hat, 0.0), D_max)

    @staticmethod
    def law(law: sp.Expr, estimate: sp.Symbol, upper: sp.Expr) -> sp.Expr:
        """The law with its positive part switched off at estimate >= upper (U(0) = 1: on at the
        boundary itself). The D_hat law needs no switch at 0: eta e_n s(z_n) >= 0 and the leakage
        -sigma w D_hat >= 0 wherever D_hat <= 0, so the free law never pushes D_hat below 0."""
        return law - sp.Heaviside(estimate - upper, 1) * sp.Max(law, 0)

    @staticmethod
    def law_value(D_max: float | None, D_hat: float, f: float) -> float:
        return 0.0 if D_max is not None and D_hat >= D_max and f > 0.0 else f

    @classmethod
    def runtime_gains(cls, m: PlantModel, gain: GainMaker) -> dict[str, Any]:
        if m.D_max is not None:
            return dict(D_max=gain("D_max", m.D_max, "D_max > 0: D_hat is kept in [0, D_max]", latex=r"D_{\max}"))
        return {}

    @classmethod
    def show(cls, m: PlantModel) -> list[str]:
        if m.D_max is None:
            return []
        return [f"# D_max = {float(m.D_max):g}: u uses D_bar = min(max(D_hat, 0), D_max); the D_hat law is projected"]

    @classmethod
    def c_constants(cls, m: PlantModel, lit: Literal) -> list[tuple[str, str, str]]:
        if m.D_max is None:
            return []
        return [("D_max", lit(float(m.D_max)), "D_hat is kept in [0, D_max]: projection through its history")]

"""The spec reader's deployable modifications of the design
(docs/method.md#deployable-modifications): `_ModificationsReader` parses design.preset,
boundary_layer, D_max, dead_zone and leakage into the DesignSpec fields they set. Their rules
(the eps_inf of boundary_layer: auto | adaptive, the width of dead_zone: auto, the bound on a
leakage rate) run when the model is built: fogen.design.modifications.
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from fogen.frontend.reader_base import _ReaderBase
from fogen.frontend.schema import LAYER_RULES, LEAKAGE_KINDS, PRESETS, LeakageSpec, _LEAKAGE_OPTIONAL
from fogen.frontend.yaml_tree import TAG, Scalar

_ADAPTIVE_TEXT = Scalar("adaptive", TAG + "str")   # the sampled preset's layer (docs/method.md#presets)


class _ModificationsReader(_ReaderBase):
    """design.preset, boundary_layer, D_max, dead_zone, leakage."""

    def modifications(self, design: dict[str, Any], eps_min: sp.Rational) -> dict[str, Any]:
        """preset, boundary_layer, D_max, leakage, dead_zone; the DesignSpec fields they set.
        A preset gives defaults; a key written in the design overrides them. boundary_layer: auto |
        adaptive keeps eps_min 0 and dead_zone: auto has no width yet: their rules set them
        (fogen.design.modifications)."""
        preset = self.option(design, "preset", "design.preset", PRESETS)
        D_max = self.positive(design["D_max"], "design.D_max", "the bound D_max of D_hat") if "D_max" in design else None
        layer = design.get("boundary_layer", _ADAPTIVE_TEXT if preset == "sampled" else None)
        out: dict[str, Any] = dict(preset=preset, D_max=D_max, boundary_layer=None)
        if preset == "sampled" and D_max is None:
            self.fail("design.D_max", "preset sampled needs D_max, the bound the projection keeps D_hat in "
                      "(at least the disturbance bound you design for)", at="design.preset")
        if layer is not None:
            if "eps_min" in design:
                self.fail("design.boundary_layer", "give either boundary_layer or eps_min (the same floor of "
                                                   "epsilon), not both")
            rule = layer.text.strip() if isinstance(layer, Scalar) and layer.kind == "str" else None
            if rule in LAYER_RULES:
                if D_max is None:
                    self.fail("design.boundary_layer", f"boundary_layer: {rule} needs design.D_max (the rule "
                                                       "eps_inf = D_max h^alpha / (lambda*/2 - (c_1+...+c_n) h^alpha) "
                                                       "uses it)")
                out.update(boundary_layer=rule)
            else:
                number = self.number(self.scalar(layer, "design.boundary_layer", "auto, adaptive or a number"),
                                     "design.boundary_layer")
                if number <= 0:
                    self.fail("design.boundary_layer", f"the boundary layer eps_inf must be > 0, got {layer.text}")
                out.update(boundary_layer="fixed", eps_min=number)
        auto = isinstance(design.get("dead_zone"), Scalar) and design["dead_zone"].text.strip() == "auto"
        dead_zone = "auto" if auto else self.flag(design, "dead_zone", "design.dead_zone")   # auto: its rule sizes it
        if dead_zone is True and out["boundary_layer"] is None and eps_min <= 0:
            self.fail("design.dead_zone", "the dead zone |z_n| <= eps needs a boundary layer "
                                          "(design.boundary_layer or preset: sampled): without one eps(t) -> 0")
        out.update(dead_zone=dead_zone, leakage=self.leakage(design.get("leakage")))
        return out

    def leakage(self, value: Any) -> LeakageSpec:
        if value is None:
            return LeakageSpec()
        sec = self.mapping(value, "design.leakage", (), _LEAKAGE_OPTIONAL)
        sigmas = {}
        for key in ("sigma_theta", "sigma_rho", "sigma_D"):
            if key in sec:
                path = f"design.leakage.{key}"
                sigma = self.number(sec[key], path)
                if sigma < 0:
                    self.fail(path, f"the leakage rate {key} must be >= 0, got {sec[key].text}")
                sigmas[key] = sigma
        kind = self.option(sec, "kind", "design.leakage.kind", LEAKAGE_KINDS)
        return LeakageSpec(**sigmas, kind=kind)

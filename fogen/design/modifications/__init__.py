"""The deployable modifications of the design (docs/method.md#deployable-modifications), one
module and one class each (the interface: base.py):

    boundary_layer   eps(t) = max(e^{-a t}, eps_inf); auto | adaptive: eps_inf by the stability rule
    projection       D_bar = min(max(D_hat, 0), D_max) in u; the D_hat law projected onto [0, D_max]
    leakage          -sigma w_i est in each law's gain, w_i = 1 (sigma) or |z_i| (e-modification)
    dead_zone        the z_n-driven laws use z_Delta = z_n - min(max(z_n, -w), w)
    saturation       u = sat(v); auxiliary: the anti-windup state chi

None of these is the paper's design; each is off by default, and with all of them off
fogen.design.derive builds the paper's controller expression for expression. The reader only
parses their keys (fogen.frontend.reader_modifications, reader_actuator); their rules run when
the model is built (`model_fields`). Non-smooth functions appear only through Max, Min, Abs and
Heaviside(., 1) (U(0) = 1), which every stage translates (CasADi fmax/fmin/fabs/>=, the
40-digit reference, the DAG's almost-everywhere derivatives).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from fogen.design.modifications.base import Modification, saturate
from fogen.design.modifications.boundary_layer import BoundaryLayer
from fogen.design.modifications.dead_zone import DeadZone
from fogen.design.modifications.leakage import Leakage
from fogen.design.modifications.projection import Projection
from fogen.design.modifications.saturation import Saturation

if TYPE_CHECKING:
    from fogen.frontend.spec import PlantSpec

#: every modification, in the layout order of their runtime gains (<name>_gains) and of `fogen show`
MODIFICATIONS: tuple[type[Modification], ...] = (BoundaryLayer, Projection, Leakage, DeadZone, Saturation)

__all__ = ["MODIFICATIONS", "BoundaryLayer", "DeadZone", "Leakage", "Modification", "Projection", "Saturation",
           "model_fields", "saturate"]


def model_fields(spec: PlantSpec) -> dict[str, Any]:
    """The PlantModel fields of every modification, by its rule (SpecError where one refuses)."""
    out: dict[str, Any] = {}
    for mod in MODIFICATIONS:
        out.update(mod.fields(spec))
    return out

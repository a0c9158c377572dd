"""What every deployable modification holds (docs/method.md#deployable-modifications).

A modification is a class of class methods and constants, never instantiated:

    kind          its name ("boundary_layer")
    spec_keys     the spec keys it reads (the reader parses them: fogen.frontend.reader_modifications)
    anchor        its section of docs/method.md
    gain_fields   the PlantModel fields that become runtime gains (docs/method.md#runtime-gains)
    fields        the design rule: the spec's parsed keys -> the PlantModel fields it sets
    active        whether it is on in a model
    runtime_gains its fields as gain symbols (in the layout of <name>_gains)
    show          its lines of `fogen show`
    c_constants   its entries of the header's design-constants comment
and, in its own module, the derivation's hook (sympy) and the float value verify checks it by.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, ClassVar

import sympy as sp

if TYPE_CHECKING:
    from fogen.design.model import PlantModel
    from fogen.frontend.spec import PlantSpec

#: gain(name, default, meaning, latex=...) -> the gain's symbol (fogen.design.model.with_runtime_gains)
GainMaker = Callable[..., sp.Symbol]
#: literal(value) -> the C literal of a float in the build's precision
Literal = Callable[[float], str]


class Modification:
    """The interface; the defaults are those of a modification with no rule, gain or C entry."""

    kind: ClassVar[str]
    spec_keys: ClassVar[tuple[str, ...]]
    anchor: ClassVar[str]
    gain_fields: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def fields(cls, spec: PlantSpec) -> dict[str, Any]:
        """The PlantModel fields this modification sets, from the parsed spec (its design rule)."""
        raise NotImplementedError

    @classmethod
    def active(cls, m: PlantModel) -> bool:
        raise NotImplementedError

    @classmethod
    def runtime_gains(cls, m: PlantModel, gain: GainMaker) -> dict[str, Any]:
        """The gain_fields as symbols made by `gain` (those in force), in layout order."""
        return {}

    @classmethod
    def show(cls, m: PlantModel) -> list[str]:
        return []

    @classmethod
    def c_constants(cls, m: PlantModel, lit: Literal) -> list[tuple[str, str, str]]:
        """(name, C literal, meaning) for the header's design constants (comments, not macros)."""
        return []


def saturate(v: sp.Expr, lower: sp.Expr, upper: sp.Expr) -> sp.Expr:
    """min(max(v, lower), upper): v clamped to [lower, upper]."""
    return sp.Min(sp.Max(v, lower), upper)

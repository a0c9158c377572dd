"""The one registry of the smooth functions a spec may use.

Each entry says how the function is built in sympy (the spec parser), how it
is evaluated in floating point (the spec's g checks) and in high precision
(fogen verify's 40-digit reference), how CasADi builds it (the graph
compiler) and which libm call prints it (the C printer). A function added
here is available in every stage at once.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mpmath
import sympy as sp


@dataclass(frozen=True)
class SmoothFunction:
    name: str                      # spelling in a spec and the libm name in double (f suffix in float)
    sympy: Callable                # constructor of the sympy expression
    numeric: Callable              # float evaluation (math)
    mp: Callable                   # high-precision evaluation (mpmath)

    @property
    def casadi(self) -> Callable:
        """The CasADi SX builder of the same name (casadi imported on first use: a warm
        simulate of a cached build never needs it)."""
        import casadi

        return getattr(casadi, self.name)

    @property
    def casadi_op(self) -> int:
        """The CasADi opcode the C printer prints as the libm call."""
        import casadi

        return getattr(casadi, f"OP_{self.name.upper()}")


SPEC_FUNCTIONS: dict[str, SmoothFunction] = {f.name: f for f in (
    SmoothFunction("sin", sp.sin, math.sin, mpmath.sin),
    SmoothFunction("cos", sp.cos, math.cos, mpmath.cos),
    SmoothFunction("tan", sp.tan, math.tan, mpmath.tan),
    SmoothFunction("exp", sp.exp, math.exp, mpmath.exp),
    SmoothFunction("log", sp.log, math.log, mpmath.log),
    SmoothFunction("sqrt", sp.sqrt, math.sqrt, mpmath.sqrt),
    SmoothFunction("sinh", sp.sinh, math.sinh, mpmath.sinh),
    SmoothFunction("cosh", sp.cosh, math.cosh, mpmath.cosh),
    SmoothFunction("tanh", sp.tanh, math.tanh, mpmath.tanh),
    SmoothFunction("atan", sp.atan, math.atan, mpmath.atan),
)}

#: sympy function class -> registry entry (sqrt is a Pow in sympy: handled as a power)
BY_SYMPY: dict[type, SmoothFunction] = {f.sympy: f for f in SPEC_FUNCTIONS.values() if isinstance(f.sympy, type)}

#: libm functions the emitted C uses beyond the spec's: name -> arity (CasADi opcode OP_<NAME>)
C_ONLY_LIBM: dict[str, int] = {"fabs": 1, "pow": 2, "fmax": 2, "fmin": 2, "hypot": 2}


def libm_by_opcode() -> dict[int, tuple[str, int]]:
    """CasADi opcode -> (libm name in double, arity) for every libm call the C printer emits."""
    import casadi

    out = {f.casadi_op: (f.name, 1) for f in SPEC_FUNCTIONS.values()}
    out.update({getattr(casadi, f"OP_{name.upper()}"): (name, arity) for name, arity in C_ONLY_LIBM.items()})
    out[casadi.OP_CONSTPOW] = ("pow", 2)
    return out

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

import casadi as ca
import mpmath
import sympy as sp


@dataclass(frozen=True)
class SmoothFunction:
    name: str                      # spelling in a spec and the libm name in double (f suffix in float)
    sympy: Callable                # constructor of the sympy expression
    numeric: Callable              # float evaluation (math)
    mp: Callable                   # high-precision evaluation (mpmath)
    casadi: Callable               # SX builder
    casadi_op: int                 # CasADi opcode the C printer prints as the libm call


SPEC_FUNCTIONS: dict[str, SmoothFunction] = {f.name: f for f in (
    SmoothFunction("sin", sp.sin, math.sin, mpmath.sin, ca.sin, ca.OP_SIN),
    SmoothFunction("cos", sp.cos, math.cos, mpmath.cos, ca.cos, ca.OP_COS),
    SmoothFunction("tan", sp.tan, math.tan, mpmath.tan, ca.tan, ca.OP_TAN),
    SmoothFunction("exp", sp.exp, math.exp, mpmath.exp, ca.exp, ca.OP_EXP),
    SmoothFunction("log", sp.log, math.log, mpmath.log, ca.log, ca.OP_LOG),
    SmoothFunction("sqrt", sp.sqrt, math.sqrt, mpmath.sqrt, ca.sqrt, ca.OP_SQRT),
    SmoothFunction("sinh", sp.sinh, math.sinh, mpmath.sinh, ca.sinh, ca.OP_SINH),
    SmoothFunction("cosh", sp.cosh, math.cosh, mpmath.cosh, ca.cosh, ca.OP_COSH),
    SmoothFunction("tanh", sp.tanh, math.tanh, mpmath.tanh, ca.tanh, ca.OP_TANH),
    SmoothFunction("atan", sp.atan, math.atan, mpmath.atan, ca.atan, ca.OP_ATAN),
)}

#: sympy function class -> registry entry (sqrt is a Pow in sympy: handled as a power)
BY_SYMPY: dict[type, SmoothFunction] = {f.sympy: f for f in SPEC_FUNCTIONS.values() if isinstance(f.sympy, type)}

#: libm functions the emitted C uses beyond the spec's: name -> CasADi opcode, arity
C_ONLY_LIBM: dict[str, tuple[int, int]] = {
    "fabs": (ca.OP_FABS, 1), "pow": (ca.OP_POW, 2), "fmax": (ca.OP_FMAX, 2), "fmin": (ca.OP_FMIN, 2),
    "hypot": (ca.OP_HYPOT, 2),
}


def libm_by_opcode() -> dict[int, tuple[str, int]]:
    """CasADi opcode -> (libm name in double, arity) for every libm call the C printer emits."""
    out = {f.casadi_op: (f.name, 1) for f in SPEC_FUNCTIONS.values()}
    out.update({op: (name, arity) for name, (op, arity) in C_ONLY_LIBM.items()})
    out[ca.OP_CONSTPOW] = ("pow", 2)
    return out

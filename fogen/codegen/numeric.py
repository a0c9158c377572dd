"""Numeric evaluation of derived expressions in double precision, through CasADi.

casadi_function(ctrl, exprs) builds one CasADi SX function

    f(b) = [e_1(b), ..., e_m(b)],   b = the controller's base variables (sorted),

with every intermediate of the derivation's DAG shared, as in the emitted C
(SympyToCasadi, precision "double"). `f.map(N)` evaluates it column-wise on N
points at once. Used by `fogen verify` (partials, design identity) and the
paper study (the chain-rule value CR_{i-1} along a run).
"""

from __future__ import annotations

import casadi as ca
import sympy as sp

from fogen.codegen.casadi_graph import SympyToCasadi
from fogen.design.derive import Derivation

__all__ = ["casadi_function"]


def casadi_function(ctrl: Derivation, exprs: list[sp.Expr]) -> tuple[ca.Function, list[sp.Symbol]]:
    """(f, base): f a CasADi function of one vector argument, the values of `base` in
    that order (the controller's base variables sorted by sympy.default_sort_key),
    returning the column vector of `exprs`."""
    base = sorted(ctrl.dag.base, key=sp.default_sort_key)
    sym = ca.SX.sym("b", len(base))
    conv = SympyToCasadi(ctrl.dag, {b: sym[k] for k, b in enumerate(base)}, "double")
    for s in ctrl.dag.needed(exprs):
        conv(s)
    return ca.Function("probe", [sym], [ca.vertcat(*[conv(e) for e in exprs])]), base

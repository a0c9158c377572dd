"""The sympy symbols every stage agrees on. Spec expressions are parsed into
these, so a name in YAML and a symbol in the derivation are the same object."""

from __future__ import annotations

import sympy as sp

TIME = sp.Symbol("t", real=True)


def state(i: int) -> sp.Symbol:
    """x_i, 1-based."""
    return sp.Symbol(f"x{i}", real=True)


def states(n: int) -> tuple[sp.Symbol, ...]:
    return tuple(state(i) for i in range(1, n + 1))


def unit_step(arg: sp.Expr) -> sp.Expr:
    """U(s): 1 for s >= 0, else 0 (right-continuous, U(0) = 1)."""
    return sp.Heaviside(arg, 1)

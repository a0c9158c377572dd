"""The small typed interface between the code generation stages.

    FunctionSpec   what one emitted function computes (symbolic: ports + expressions)
    GraphFunction  the same function compiled by CasADi to an instruction list
    Port           one C argument (scalar by value, array by pointer)

functions.py builds the FunctionSpec table from the Derivation,
casadi_graph.py compiles each one, cprinter.py prints the instructions and
emit.py renders the files; checks read the same table (no second copy).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import sympy as sp


@dataclass(frozen=True)
class Port:
    """A C argument: a scalar by value or an array by pointer."""

    name: str
    symbols: tuple[sp.Symbol, ...] | None   # inputs only; None for outputs
    size: int
    doc: str
    scalar: bool = False


@dataclass(frozen=True)
class Instruction:
    op: int
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    constant: float | None


@dataclass(frozen=True)
class FunctionSpec:
    """One emitted function: inputs, outputs, and the expressions of each output port."""

    name: str                                   # without the spec prefix, e.g. "control_law"
    doc: str
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]
    exprs: tuple[tuple[sp.Expr, ...], ...]      # one tuple per output port

    @property
    def flat_exprs(self) -> tuple[sp.Expr, ...]:
        return tuple(e for es in self.exprs for e in es)


@dataclass(frozen=True)
class GraphFunction:
    """One emitted function, compiled to an instruction list."""

    name: str                       # without the spec prefix, e.g. "control"
    doc: str
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]
    instructions: tuple[Instruction, ...]
    work_size: int
    ops_tree: int                   # operations if every shared node were written out (no sharing)
    ops_graph: int                  # operations of the graph before casadi.cse
    ops: int                        # operations emitted (after casadi.cse)
    function: ca.Function           # the CasADi function (numeric reference in tests)
    spec: FunctionSpec | None = None  # what it computes, symbolically
    labels: tuple[str | None, ...] = ()  # per instruction: the derivation's name of the value it computes

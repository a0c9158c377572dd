"""A CasADi SX function evaluated over many rows at once with numpy.

CasADi's virtual machine evaluates an SXFunction's instruction list one row at a
time (a map of it loops over the rows); a run's z_i and alpha_i need it at every
logged node, 40001 rows for a 40 s run of Example 1. `RowProgram` walks the same
instruction list once, each instruction applied to a whole column of rows:

    w_k = op(w_i, w_j)        (numpy ufunc on arrays of length rows)

For the operations whose IEEE 754 result is the correctly rounded value of the exact
one (+, -, *, /, neg, inv = 1/x, sq = x*x, sqrt, fabs, fmin, fmax, assign, twice = x+x) the
float64 result is the same bits whatever evaluates it, so the rows are bit-identical
to CasADi's (tests/test_graph_rows.py checks that on random graphs). A function with
any other operation (sin, exp, pow, ...: libm's rounding is not numpy's) has no
program (`of` returns None): the caller maps it with CasADi.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

__all__ = ["RowProgram"]


@functools.lru_cache(maxsize=1)
def _operations() -> tuple[dict[int, Any], dict[int, Any], dict[str, int]]:
    import casadi as ca

    binary = {ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
              ca.OP_FMIN: np.fmin, ca.OP_FMAX: np.fmax}
    unary = {ca.OP_NEG: np.negative, ca.OP_INV: np.reciprocal, ca.OP_SQ: np.square, ca.OP_SQRT: np.sqrt, ca.OP_FABS: np.fabs,
             ca.OP_ASSIGN: np.positive, ca.OP_TWICE: lambda a: np.add(a, a)}
    codes = {"const": ca.OP_CONST, "input": ca.OP_INPUT, "output": ca.OP_OUTPUT}
    return binary, unary, codes


class RowProgram:
    """The instruction list of one dense SXFunction as numpy operations on columns."""

    def __init__(self, steps: list[tuple], n_out: list[int]):
        self._steps = steps
        self._n_out = n_out

    @classmethod
    def of(cls, fn) -> RowProgram | None:
        """The program of casadi.Function fn, or None: not an SXFunction, a sparse input or
        output, or an operation outside the exactly rounded ones."""
        if not fn.is_a("SXFunction"):
            return None
        if not (all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in()))
                and all(fn.sparsity_out(i).is_dense() for i in range(fn.n_out()))):
            return None
        binary, unary, codes = _operations()
        steps: list[tuple] = []
        for k in range(fn.n_instructions()):
            op, ins, out = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
            if op == codes["const"]:
                steps.append(("const", out[0], float(fn.instruction_constant(k))))
            elif op == codes["input"]:                       # ins: (input, nonzero)
                steps.append(("input", out[0], ins[0], ins[1]))
            elif op == codes["output"]:                      # out: (output, nonzero)
                steps.append(("output", out[0], out[1], ins[0]))
            elif op in binary:
                steps.append(("binary", out[0], binary[op], ins[0], ins[1]))
            elif op in unary:
                steps.append(("unary", out[0], unary[op], ins[0]))
            else:
                return None
        return cls(steps, [fn.nnz_out(i) for i in range(fn.n_out())])

    def __call__(self, args: list[np.ndarray], rows: int) -> list[np.ndarray]:
        """args: one (rows, nnz) float64 array per input; one (rows, nnz) array per output."""
        work: dict[int, Any] = {}
        outs = [np.zeros((rows, n)) for n in self._n_out]
        with np.errstate(all="ignore"):              # inf and NaN as CasADi gives them, silently
            self._run(args, work, outs)
        return outs

    def _run(self, args, work, outs) -> None:
        for step in self._steps:
            kind = step[0]
            if kind == "binary":
                work[step[1]] = step[2](work[step[3]], work[step[4]])
            elif kind == "unary":
                work[step[1]] = step[2](work[step[3]])
            elif kind == "input":
                work[step[1]] = args[step[2]][:, step[3]]
            elif kind == "const":
                work[step[1]] = np.float64(step[2])
            else:
                outs[step[1]][:, step[2]] = work[step[3]]

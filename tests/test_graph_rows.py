"""fogen.simulation.graph_rows: a CasADi SX function over many rows with numpy gives CasADi's
own bits for the exactly rounded operations, and refuses every other operation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fogen.simulation.graph_rows import RowProgram

BINARY = [lambda a, b: a + b, lambda a, b: a - b, lambda a, b: a * b, lambda a, b: a / b,
          ca.fmin, ca.fmax]
UNARY = [lambda a: -a, lambda a: a * a, lambda a: ca.sqrt(ca.fabs(a)), ca.fabs, lambda a: 2 * a,
         lambda a: a + 0.1]


def random_function(seed: int, size: int = 60) -> ca.Function:
    """A random graph of the exactly rounded operations over three inputs (one a vector)."""
    rng = np.random.default_rng(seed)
    x, y, v = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("v", 3)
    pool = [x, y, v[0], v[1], v[2], ca.SX(rng.uniform(-3, 3))]
    for _ in range(size):
        if rng.random() < 0.6:
            a, b = (pool[k] for k in rng.integers(0, len(pool), 2))
            pool.append(BINARY[rng.integers(len(BINARY))](a, b))
        else:
            pool.append(UNARY[rng.integers(len(UNARY))](pool[rng.integers(0, len(pool))]))
    outs = [ca.vertcat(pool[-1], pool[-2]), pool[-3], ca.vertcat(*pool[-6:-3])]
    return ca.Function("f", [x, y, v], outs)


def casadi_rows(fn: ca.Function, args: list[np.ndarray]) -> list[np.ndarray]:
    out = fn.map(args[0].shape[0])(*[a.T for a in args])
    return [np.array(o).T for o in (out if isinstance(out, (list, tuple)) else [out])]


@pytest.mark.parametrize("seed", range(12))
def test_rows_are_casadis_bits(seed):
    fn = random_function(seed)
    program = RowProgram.of(fn)
    assert program is not None
    rng = np.random.default_rng(100 + seed)
    rows = 2001
    args = [rng.standard_normal((rows, 1)) * 10 ** rng.uniform(-3, 3, (rows, 1)),
            rng.standard_normal((rows, 1)), rng.standard_normal((rows, 3))]
    args[1][:5] = [[0.0], [-0.0], [np.inf], [-np.inf], [np.nan]]        # signed zeros, infinities, NaN
    for got, ref in zip(program(args, rows), casadi_rows(fn, args)):
        assert got.shape == ref.shape
        same = (got.view(np.int64) == ref.view(np.int64)) | (np.isnan(got) & np.isnan(ref))
        assert same.all(), f"{(~same).sum()} of {same.size} values differ"


def test_other_operations_have_no_program():
    x = ca.SX.sym("x")
    for expr in (ca.sin(x), ca.exp(x), x ** 2.5, ca.tanh(x), ca.atan2(x, x + 1)):
        assert RowProgram.of(ca.Function("f", [x], [expr + x])) is None
    assert RowProgram.of(ca.Function("f", [x], [x * x + 1])) is not None
    mx = ca.MX.sym("m")
    assert RowProgram.of(ca.Function("f", [mx], [mx * 2])) is None           # not an SXFunction

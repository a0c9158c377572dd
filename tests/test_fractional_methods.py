"""The method dataclasses of fogen.fractional (methods.py): every method achieves the order
it declares, solve() holds each to its contract (the jacobian for the implicit ones only),
and docs/integrator.md#methods is their capability table."""

import math
from pathlib import Path

import numpy as np
import pytest

from fogen.fractional import METHODS
from fogen.fractional.fixed_memory import design_scheme
from fogen.fractional.methods import capability_table

ROOT = Path(__file__).resolve().parent.parent
NS = [20, 40, 80, 160]


def _method(cls, alpha, h):
    if cls.memory == "fixed":
        return cls(design_scheme(alpha, h, 1.0), graded_startup=False)
    return cls(alpha, h)


def _t2_problem(a):
    """y = t^2 solves D^a y = Gamma(3)/Gamma(3-a) t^(2-a) - y + t^2, y(0) = 0."""
    g = math.gamma(3.0) / math.gamma(3.0 - a)
    return (lambda t, y: g * t ** (2.0 - a) - y + t * t), (lambda t, y: np.array([[-1.0]]))


@pytest.mark.parametrize("cls", METHODS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("alpha", [0.7, 0.9])
def test_declared_order_is_observed(cls, alpha):
    """The observed order on the smooth solution y = t^2 (last halving of h = 1/20 .. 1/160)
    is the method's `order` to 0.15 (min(2, 1 + 2a) PECE, min(2, 1 + a) ABM, 1 GL and
    backward Euler, 2 the exact trapezoid correctors)."""
    f, jac = _t2_problem(alpha)
    errs = []
    for n in NS:
        sol = _method(cls, alpha, 1.0 / n).solve(f, 0.0, n, jacobian=jac if cls.implicit else None)
        assert math.isclose(sol.t[-1], 1.0)
        errs.append(np.abs(sol.y[:, 0] - sol.t ** 2).max())
    order = math.log2(errs[-2] / errs[-1])
    assert abs(order - cls.order.at(alpha)) <= 0.15, (errs, order)


@pytest.mark.parametrize("cls", METHODS, ids=lambda c: c.__name__)
def test_solve_takes_the_jacobian_exactly_when_implicit(cls):
    f, jac = _t2_problem(0.5)
    method = _method(cls, 0.5, 0.1)
    with pytest.raises(ValueError, match="implicit" if cls.implicit else "explicit"):
        method.solve(f, 0.0, 10, jacobian=None if cls.implicit else jac)
    sol = method.solve(f, 0.0, 10, jacobian=jac if cls.implicit else None)
    assert (sol.newton is not None) == cls.implicit
    assert (sol.beyond is not None) == (cls.memory == "fixed")


def test_docs_list_every_method():
    text = (ROOT / "docs" / "integrator.md").read_text(encoding="utf-8")
    assert "\n## Methods\n" in text
    assert capability_table(METHODS) in text

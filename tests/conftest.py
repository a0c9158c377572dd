"""Shared fixtures: build specs without YAML, paths of the bundled examples."""

from __future__ import annotations

from pathlib import Path

import pytest
import sympy as sp

from fogen.design.derive import derive
from fogen.design.model import build_model
from fogen.frontend.spec import DesignSpec, IntegratorSpec, PlantSpec
from fogen.core.symbols import states

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true",
                     help="rewrite generated/ from the examples instead of comparing")


@pytest.fixture
def update_golden(request) -> bool:
    return request.config.getoption("--update-golden")


def make_spec(phi, g=1, c=None, Gamma=None, lam=None, eta=1, a=1, name="plant",
              robust="sg", eps_min=0, alpha=sp.Rational(9, 10), chain_rule="paper") -> PlantSpec:
    """A PlantSpec from python values (phi: list of lists of sympy expressions)."""
    n = len(phi)
    q = [sum(len(f) for f in phi[:i + 1]) for i in range(n)]
    R = sp.Rational
    return PlantSpec(
        name=name, alpha=R(alpha), phi=tuple(tuple(sp.sympify(e) for e in f) for f in phi),
        g=sp.sympify(g),
        design=DesignSpec(
            c=tuple(R(v) for v in (c or [2] * n)),
            Gamma=tuple(sp.ImmutableMatrix(sp.eye(qi) * R(s)) for qi, s in zip(q, Gamma or [1] * n)),
            lam=tuple(R(v) for v in (lam or [1] * (n - 1))), eta=R(eta), a=R(a),
            eps_min=R(eps_min), robust=robust, chain_rule=chain_rule),
        integrator=IntegratorSpec(R(1, 100), R(100), R(1, 10**9)),
        spec_hash="0" * 64,
    )


def chain_spec(n: int, **kw) -> PlantSpec:
    """A strict-feedback chain of order n with scalar nonlinear regressors."""
    x = states(n)
    phi = [[sp.sin(x[i]) + x[i] ** 2 * x[0] / (1 + x[i] ** 2)] for i in range(n)]
    return make_spec(phi, name=f"chain{n}", **kw)


@pytest.fixture
def controller_of():
    return lambda spec: derive(build_model(spec))

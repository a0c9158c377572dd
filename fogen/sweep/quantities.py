"""The quantities a sweep or a tuning run may vary, and how a case's values enter a spec.

Names (0-based indices, as in the spec's YAML lists):

    theta[i][k]          simulation.theta[i][k]               true parameter theta_{i+1}[k+1]
    x0[i]                simulation.x0[i]                     x_{i+1}(0)
    est0.theta_v[i][k]   simulation.initial_estimates.theta_v[i][k]   theta_hat_{v,i+1}[k+1](0)
    est0.rho[i]          simulation.initial_estimates.rho[i]  rho_hat_{i+1}(0)
    est0.D               simulation.initial_estimates.D       D_hat(0)
    d_scale              d(t) -> d_scale * d(t)               (any real; 1 = the spec's d)
    c[i]                 design.c[i]                          c_{i+1} > 0
    Gamma[i]             design.Gamma[i]                      Gamma_{i+1} = value * I (q_{i+1} x q_{i+1}) > 0
    lambda[i]            design.lambda[i]                     lambda_{i+1} > 0
    eta, a               design.eta, design.a                 > 0
    h                    simulation.h and integrator.h        the step / sampling period > 0

The first six are run-time inputs of the emitted simulation driver (no new C);
the design quantities and h are compile-time constants of the emitted C today, so
every distinct combination of them is a distinct controller build (cached per
worker; see fogen/sweep/evaluate.py).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Mapping

import sympy as sp

from fogen.frontend.spec import DEFAULT_HORIZON_STEPS, PlantSpec

_INDEXED = re.compile(r"(theta|est0\.theta_v)\[(\d+)\]\[(\d+)\]|(x0|est0\.rho|c|Gamma|lambda)\[(\d+)\]"
                      r"|(est0\.D|d_scale|eta|a|h)")
DESIGN_KINDS = frozenset({"c", "Gamma", "lambda", "eta", "a", "h"})
POSITIVE_KINDS = DESIGN_KINDS
NAMES_HELP = ("theta[i][k], x0[i], est0.theta_v[i][k], est0.rho[i], est0.D, d_scale, "
              "c[i], Gamma[i], lambda[i], eta, a, h")


@dataclass(frozen=True)
class Quantity:
    """One named quantity: its kind (the name without indices) and 0-based indices."""

    name: str
    kind: str
    index: tuple[int, ...]

    @property
    def design(self) -> bool:
        """True when the value is compiled into the controller (a new build per value)."""
        return self.kind in DESIGN_KINDS

    @property
    def positive(self) -> bool:
        return self.kind in POSITIVE_KINDS


class QuantityError(ValueError):
    """A name that is not a quantity, or an index out of range for the spec."""


def parse_quantity(name: str, spec: PlantSpec) -> Quantity:
    """The Quantity `name` names, checked against the spec's sizes (n, p_i, q_i)."""
    match = _INDEXED.fullmatch(name)
    if match is None:
        raise QuantityError(f"unknown quantity '{name}'; known: {NAMES_HELP}")
    if match.group(1):
        kind, index = match.group(1), (int(match.group(2)), int(match.group(3)))
    elif match.group(4):
        kind, index = match.group(4), (int(match.group(5)),)
    else:
        kind, index = match.group(6), ()
    n = spec.n
    sizes = {                                   # length of each indexed level
        "theta": (n, spec.p), "est0.theta_v": (n, spec.q),
        "x0": (n,), "c": (n,), "Gamma": (n,), "lambda": (n - 1,), "est0.rho": (n - 1,),
    }
    if kind in sizes:
        shape = sizes[kind]
        outer = shape[0]
        if outer == 0:
            raise QuantityError(f"'{name}': the plant has n = 1, so there is no {kind}")
        if index[0] >= outer:
            raise QuantityError(f"'{name}': index {index[0]} is out of range: {kind} has indices 0..{outer - 1}")
        if len(index) == 2:
            inner = shape[1][index[0]]
            if index[1] >= inner:
                raise QuantityError(f"'{name}': index {index[1]} is out of range: {kind}[{index[0]}] has "
                                    f"indices 0..{inner - 1}")
    return Quantity(name, kind, index)


def rational(value: float) -> sp.Rational:
    """The exact Rational of a float's shortest decimal text (0.1 -> 1/10)."""
    return sp.Rational(repr(float(value)))


def _set(values: tuple, index: int, value) -> tuple:
    items = list(values)
    items[index] = value
    return tuple(items)


def _set2(rows: tuple[tuple, ...], i: int, k: int, value) -> tuple[tuple, ...]:
    return _set(rows, i, _set(rows[i], k, value))


def apply_values(spec: PlantSpec, values: Mapping[str, float], t_end: float | None = None) -> PlantSpec:
    """The spec with the named quantities set (dataclasses.replace; exact Rationals), and
    simulation.t_end set to t_end when given. The integrator's tables are built for the
    simulation step h and a horizon of at least t_end (its default horizon 10^6 h scales with h)."""
    if spec.simulation is None:
        raise QuantityError(f"{spec.source}: no `simulation` section: a sweep needs theta, x0, t_end and h")
    sim, design, integ = spec.simulation, spec.design, spec.integrator
    init = sim.initial_estimates
    for name, value in sorted(values.items()):
        quantity = parse_quantity(name, spec)
        kind, index, exact = quantity.kind, quantity.index, rational(value)
        if kind == "theta":
            sim = dataclasses.replace(sim, theta=_set2(sim.theta, *index, exact))
        elif kind == "x0":
            sim = dataclasses.replace(sim, x0=_set(sim.x0, index[0], exact))
        elif kind == "est0.theta_v":
            init = dataclasses.replace(init, theta_v=_set2(init.theta_v, *index, exact))
        elif kind == "est0.rho":
            init = dataclasses.replace(init, rho=_set(init.rho, index[0], exact))
        elif kind == "est0.D":
            init = dataclasses.replace(init, D=exact)
        elif kind == "d_scale":
            sim = dataclasses.replace(sim, d=exact * spec.simulation.d)
        elif kind == "c":
            design = dataclasses.replace(design, c=_set(design.c, index[0], exact))
        elif kind == "lambda":
            design = dataclasses.replace(design, lam=_set(design.lam, index[0], exact))
        elif kind == "Gamma":
            q = spec.q[index[0]]
            design = dataclasses.replace(design, Gamma=_set(design.Gamma, index[0],
                                                            sp.ImmutableMatrix(sp.eye(q) * exact)))
        elif kind == "eta":
            design = dataclasses.replace(design, eta=exact)
        elif kind == "a":
            design = dataclasses.replace(design, a=exact)
        elif kind == "h":
            default_horizon = integ.horizon == integ.h * DEFAULT_HORIZON_STEPS
            sim = dataclasses.replace(sim, h=exact)
            integ = dataclasses.replace(integ, h=exact,
                                        horizon=exact * DEFAULT_HORIZON_STEPS if default_horizon else integ.horizon)
    sim = dataclasses.replace(sim, initial_estimates=init)
    if t_end is not None:
        sim = dataclasses.replace(sim, t_end=rational(t_end))
    if integ.horizon < sim.t_end:
        integ = dataclasses.replace(integ, horizon=sim.t_end)
    return dataclasses.replace(spec, design=design, simulation=sim, integrator=integ)

"""The quantities a sweep or a tuning run may vary, and how a case's values enter a spec.

Names (0-based indices, as in the spec's YAML lists):

    theta[i][k]          simulation.theta[i][k]               true parameter theta_{i+1}[k+1]
    x0[i]                simulation.x0[i]                     x_{i+1}(0)
    est0.theta_v[i][k]   simulation.initial_estimates.theta_v[i][k]   theta_hat_{v,i+1}[k+1](0)
    est0.rho[i]          simulation.initial_estimates.rho[i]  rho_hat_{i+1}(0)
    est0.D               simulation.initial_estimates.D       D_hat(0)
    d_scale              d(t) -> d_scale * d(t)               (any real; 1 = the spec's d)
    noise_std            simulation.noise.std                 the measurement noise's std on every x_i, >= 0
                                                              (sampled mode; the noise-aware design rules
                                                              follow it: docs/method.md#measurement-noise)
    c[i]                 design.c[i]                          c_{i+1} > 0
    Gamma[i]             design.Gamma[i]                      Gamma_{i+1} = value * I (q_{i+1} x q_{i+1}) > 0
    lambda[i]            design.lambda[i]                     lambda_{i+1} > 0
    eta, a               design.eta, design.a                 > 0
    D_max                design.D_max                         > 0 (specs with D_max only); the auto
                                                              boundary layer's eps_inf follows it
    h                    simulation.h and integrator.h        the step / sampling period > 0

The first seven are run-time inputs of the emitted simulation driver, the gains (c,
Gamma, lambda, eta, a, D_max) run-time inputs of a runtime-gain build
(docs/method.md#runtime-gains): only h is compiled in, so each distinct h is one
controller build per worker (see fogen/sweep/evaluate.py).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Mapping

import sympy as sp

from fogen.frontend.spec import PlantSpec, simulation_overrides

_INDEXED = re.compile(r"(theta|est0\.theta_v)\[(\d+)\]\[(\d+)\]|(x0|est0\.rho|c|Gamma|lambda)\[(\d+)\]"
                      r"|(est0\.D|d_scale|noise_std|eta|a|D_max|h)")
DESIGN_KINDS = frozenset({"c", "Gamma", "lambda", "eta", "a", "D_max", "h"})
POSITIVE_KINDS = DESIGN_KINDS
NAMES_HELP = ("theta[i][k], x0[i], est0.theta_v[i][k], est0.rho[i], est0.D, d_scale, noise_std, "
              "c[i], Gamma[i], lambda[i], eta, a, D_max, h")


@dataclass(frozen=True)
class Quantity:
    """One named quantity: its kind (the name without indices) and 0-based indices."""

    name: str
    kind: str
    index: tuple[int, ...]

    @property
    def design(self) -> bool:
        """True for the design quantities (the gains and h; only h needs a new build)."""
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
    if kind == "D_max" and spec.design.D_max is None:
        raise QuantityError(f"'{name}': the spec has no design.D_max (a sweep sets gains; it cannot switch the "
                            "projection on)")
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


def spec_value(quantity: Quantity, spec: PlantSpec) -> sp.Rational | None:
    """The spec's own value of a design quantity, on the scale apply_values sets it (Gamma[i]:
    s of Gamma_i = s I), or None where the spec has none there (a Gamma_i that is not a multiple
    of I, no simulation section for h). Plant quantities: None."""
    design, kind = spec.design, quantity.kind
    if kind in ("c", "lambda"):
        return (design.c if kind == "c" else design.lam)[quantity.index[0]]
    if kind == "Gamma":
        gamma = design.Gamma[quantity.index[0]]
        return gamma[0, 0] if gamma == gamma[0, 0] * sp.eye(gamma.rows) else None
    if kind in ("eta", "a", "D_max"):
        return getattr(design, kind)
    if kind == "h" and spec.simulation is not None:
        return spec.simulation.h
    return None


def rational(value: float) -> sp.Rational:
    """The exact Rational of a float's shortest decimal text (0.1 -> 1/10)."""
    return sp.Rational(repr(float(value)))


def apply_values(spec: PlantSpec, values: Mapping[str, float], t_end: float | None = None) -> PlantSpec:
    """The spec with the named quantities set, validated again as a whole: every value goes
    through fogen.frontend.spec.simulation_overrides (the reader's checks and messages, the
    one rule for the integrator of a simulation run). Values are exact Rationals of the
    floats' shortest decimal text."""
    if spec.simulation is None:
        raise QuantityError(f"{spec.source}: no `simulation` section: a sweep needs theta, x0, t_end and h")
    overrides: dict[str, object] = {}
    h = None
    init = spec.simulation.initial_estimates
    est0 = {"theta_v": [list(v) for v in init.theta_v], "rho": list(init.rho), "D": init.D}
    est0_changed = False
    for name, value in sorted(values.items()):
        quantity = parse_quantity(name, spec)
        kind, index, exact = quantity.kind, quantity.index, rational(value)
        if kind == "theta":
            overrides[f"simulation.theta[{index[0]}][{index[1]}]"] = exact
        elif kind == "x0":
            overrides[f"simulation.x0[{index[0]}]"] = exact
        elif kind == "est0.theta_v":
            est0["theta_v"][index[0]][index[1]], est0_changed = exact, True
        elif kind == "est0.rho":
            est0["rho"][index[0]], est0_changed = exact, True
        elif kind == "est0.D":
            est0["D"], est0_changed = exact, True
        elif kind == "d_scale":
            d_text = spec.tree["simulation"]["d"].text if "d" in spec.tree["simulation"] else "0"
            overrides["simulation.d"] = f"({exact})*({d_text})"
        elif kind == "noise_std":
            overrides["simulation.noise.std"] = exact
        elif kind in ("c", "lambda", "Gamma"):
            overrides[f"design.{kind}[{index[0]}]"] = exact
        elif kind in ("eta", "a", "D_max"):
            overrides[f"design.{kind}"] = exact
        elif kind == "h":
            h = exact
    if est0_changed:
        for key, value in est0.items():
            overrides[f"simulation.initial_estimates.{key}"] = value
    return simulation_overrides(spec, t_end=None if t_end is None else rational(t_end), h=h, extra=overrides)

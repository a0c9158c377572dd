"""The spec reader's design section: `_DesignReader` reads the gains c, lambda, eta, a,
eps_min, the adaptation gains Gamma_i (a scalar, a diagonal or a symmetric positive
definite matrix, checked exactly) and the options robust, chain_rule, runtime_gains into
a DesignSpec; the deployable modifications and the actuator's saturation keys come from
the readers it builds on (fogen.frontend.reader_modifications, reader_actuator).
"""

from __future__ import annotations

import itertools
from typing import Any

import sympy as sp

from fogen.frontend.reader_actuator import _ActuatorReader
from fogen.frontend.reader_base import _EMPTY
from fogen.frontend.reader_modifications import _ModificationsReader
from fogen.frontend.schema import CHAIN_RULES, ROBUST_TERMS, ActuatorSpec, DesignSpec, _DESIGN_KEYS, _DESIGN_OPTIONAL
from fogen.frontend.yaml_tree import Scalar


class _DesignReader(_ModificationsReader, _ActuatorReader):
    """design: gains, Gamma_i and options, with the modifications and saturation it holds."""

    def design(self, value: Any, n: int, q: tuple[int, ...], actuator: ActuatorSpec | None = None) -> DesignSpec:
        required = _DESIGN_KEYS + (("lambda",) if n >= 2 else ())
        design = self.mapping(value, "design", required, tuple(k for k in _DESIGN_OPTIONAL if k not in required))
        gammas = self.sequence(design["Gamma"], "design.Gamma", f"Gamma_1..Gamma_{n}", n)
        eps_min = self.number(design["eps_min"], "design.eps_min") if "eps_min" in design else sp.Integer(0)
        if eps_min < 0:
            self.fail("design.eps_min", f"the floor on epsilon must be >= 0, got {design['eps_min'].text}")
        modifications = self.modifications(design, eps_min)
        eps_min = modifications.pop("eps_min", eps_min)
        modifications.update(self.saturation(design, modifications["preset"], actuator))
        return DesignSpec(
            c=self.gains(design["c"], "design.c", "c", n),
            Gamma=tuple(self.gamma(g, i, qi) for i, (g, qi) in enumerate(zip(gammas, q), start=1)),
            lam=self.gains(design.get("lambda", _EMPTY), "design.lambda", "lambda", n - 1),
            eta=self.positive(design["eta"], "design.eta", "eta"),
            a=self.positive(design["a"], "design.a", "a (epsilon = exp(-a t))"),
            eps_min=eps_min,
            robust=self.option(design, "robust", "design.robust", ROBUST_TERMS),
            chain_rule=self.option(design, "chain_rule", "design.chain_rule", CHAIN_RULES),
            runtime_gains=self.flag(design, "runtime_gains", "design.runtime_gains"),
            **modifications,
        )

    def gamma(self, value: Any, index: int, q: int) -> sp.ImmutableMatrix:
        """Gamma_i as a scalar (s*I), q_i diagonal entries, or a symmetric PD q_i x q_i matrix."""
        path, label = f"design.Gamma[{index - 1}]", f"Gamma_{index}"
        if isinstance(value, Scalar):
            return sp.ImmutableMatrix(sp.eye(q) * self.positive(value, path, f"the scalar {label}"))
        what = f"a scalar, {q} diagonal entries or a {q}x{q} matrix for {label} (q_{index} = {q})"
        items = self.sequence(value, path, what, q)
        if all(isinstance(item, list) for item in items):
            return self.gamma_matrix(items, path, label)
        if any(isinstance(item, list) for item in items):
            self.fail(path, f"mixes numbers and rows: expected {what}")
        diagonal = (self.positive(v, f"{path}[{k}]", f"a diagonal entry of {label}") for k, v in enumerate(items))
        return sp.ImmutableMatrix(sp.diag(*diagonal))

    def gamma_matrix(self, rows: list[Any], path: str, label: str) -> sp.ImmutableMatrix:
        q = len(rows)
        matrix = sp.ImmutableMatrix([
            self.numbers(row, f"{path}[{i}]", f"row {i + 1} of the {q}x{q} matrix {label}", q)
            for i, row in enumerate(rows)
        ])
        for i, j in itertools.combinations(range(q), 2):
            if matrix[i, j] != matrix[j, i]:
                self.fail(f"{path}[{i}][{j}]", f"{label} must be symmetric: entry ({i + 1},{j + 1}) = "
                                               f"{matrix[i, j]} but ({j + 1},{i + 1}) = {matrix[j, i]}")
        order = _first_nonpositive_minor(matrix)
        if order is not None:
            self.fail(path, f"{label} is not positive definite "
                            f"(its leading principal minor of order {order} is <= 0)")
        return matrix


def _first_nonpositive_minor(matrix: sp.ImmutableMatrix) -> int | None:
    """Order of the first leading principal minor <= 0, by exact symmetric elimination
    (all pivots > 0 <=> positive definite for a symmetric matrix); None if PD."""
    work = [list(matrix.row(i)) for i in range(matrix.rows)]
    size = len(work)
    for k in range(size):
        pivot = work[k][k]
        if pivot <= 0:
            return k + 1
        for i in range(k + 1, size):
            ratio = work[i][k] / pivot
            for j in range(k + 1, size):
                work[i][j] -= ratio * work[k][j]
    return None

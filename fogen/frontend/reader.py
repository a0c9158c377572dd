"""The spec reader: validates the plain YAML tree section by section into a PlantSpec
(types in fogen.frontend.schema). Expressions go through the whitelist parser of
fogen.frontend.expr; every problem raises a SpecError naming file, key and YAML line.
`_Reader` reads the top level (name, alpha, phi, g, precision) and puts the sections
together; the sections are read by the classes it combines, one module each: the
plumbing (reader_base), design (reader_design, with reader_modifications and
reader_actuator), simulation and integrator (reader_simulation), region (reader_region).
"""

from __future__ import annotations

import itertools
import re
from typing import Any

import sympy as sp

from fogen.core.errors import SpecError
from fogen.core.examples import not_a
from fogen.core.precision import Precision
from fogen.core.symbols import states
from fogen.frontend.expr import constant_out_of_range
from fogen.frontend.gain_check import g_findings
from fogen.frontend.reader_base import _Field
from fogen.frontend.reader_design import _DesignReader
from fogen.frontend.reader_region import _RegionReader
from fogen.frontend.reader_simulation import _SimulationReader
from fogen.frontend.schema import PRECISIONS, PlantSpec, _TOP_KEYS, _TOP_OPTIONAL
from fogen.frontend.yaml_tree import shorten


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*", re.ASCII)
_MAX_NAME = 40
_C_KEYWORDS = frozenset("""
    auto break case char const continue default do double else enum extern float for goto if
    inline int long register restrict return short signed sizeof static struct switch typedef
    union unsigned void volatile while _Alignas _Alignof _Atomic _Bool _Complex _Generic
    _Imaginary _Noreturn _Static_assert _Thread_local alignas alignof bool constexpr false
    nullptr static_assert thread_local true typeof typeof_unqual
""".split())


class _Reader(_DesignReader, _SimulationReader, _RegionReader):
    """Validates the plain tree section by section; the first problem raises SpecError."""

    # -- sections --

    def plant(self, data: Any, digest: str) -> PlantSpec:
        other = not_a("spec", data)               # a sweep config or tuning space given as the spec
        if other:
            self.fail("", other)
        top = self.mapping(data, "", _TOP_KEYS, _TOP_OPTIONAL)
        name = self.c_name(top["name"])
        alpha = self.number(top["alpha"], "alpha")
        if not 0 < alpha <= 1:
            self.fail("alpha", f"the Caputo order must satisfy 0 < alpha <= 1, got {top['alpha'].text}")
        phi = self.phi(top["phi"])
        n = len(phi)
        g = self.expression(top["g"], "g", _Field("g", states(n), n))
        precision = self.option(top, "precision", "precision", PRECISIONS)
        p = tuple(len(row) for row in phi)
        q = tuple(itertools.accumulate(p))
        actuator = self.actuator(top.get("actuator"))
        design = self.design(top["design"], n, q, actuator)
        simulation = self.simulation(top["simulation"], p, q) if "simulation" in top else None
        integrator = self.integrator(top.get("integrator"), simulation, alpha)
        region = self.region(top.get("region"), n, design)
        self.domains(phi, g, region, simulation)
        self.precision_range(Precision(precision))
        return PlantSpec(
            name=name, alpha=alpha, phi=phi, g=g, design=design, precision=precision,
            simulation=simulation, integrator=integrator, region=region, actuator=actuator, source=self.source,
            spec_hash=digest,
            warnings=self.g_warnings(g, n, Precision(precision)) + self.region_warnings(region, simulation),
            lines=dict(self.lines),
        )

    def precision_range(self, precision: Precision) -> None:
        """Every number and constant of the spec is finite in the build's precision
        (the C prints it as a literal or receives it as a value of that type)."""
        for path, value in self.values:
            problem = constant_out_of_range(value, precision)
            if problem is not None:
                self.fail(path, problem)

    def c_name(self, value: Any) -> str:
        scalar = self.scalar(value, "name", "a C identifier")
        name = scalar.text
        if scalar.kind != "str" or not _IDENTIFIER.fullmatch(name):
            self.fail("name", f"'{shorten(name)}' is not a C identifier "
                              "(letters, digits and '_', not starting with a digit)")
        if len(name) > _MAX_NAME:
            self.fail("name", f"'{shorten(name)}' is too long ({len(name)} characters; at most {_MAX_NAME})")
        if name in _C_KEYWORDS:
            self.fail("name", f"'{name}' is a C keyword")
        if name.startswith("_"):
            self.fail("name", f"'{name}' starts with '_': the emitted identifiers and macros (e.g. "
                              f"{name.upper()}_NX, {name}_real) would be reserved in C; start with a letter")
        return name

    def phi(self, value: Any) -> tuple[tuple[sp.Expr, ...], ...]:
        rows = self.sequence(value, "phi", "one regressor list phi_i per state")
        if not rows:
            self.fail("phi", "phi is empty: give one list phi_i per state (n >= 1)")
        n = len(rows)
        out = []
        for i, row in enumerate(rows, start=1):
            path = f"phi[{i - 1}]"
            what = f"the regressor phi_{i}; for one entry write [\"...\"]"
            entries = self.sequence(row, path, what)
            if not entries:
                self.fail(path, f"phi_{i} is empty: each regressor needs p_{i} >= 1 entries")
            field = _Field(f"phi_{i}", states(i), n, strict_feedback=True)
            out.append(tuple(self.expression(e, f"{path}[{k}]", field) for k, e in enumerate(entries)))
        return tuple(out)

    # -- g --

    def g_warnings(self, g: sp.Expr, n: int, precision: Precision) -> tuple[str, ...]:
        """Error if g is identically zero or a constant below G_MIN; a warning if it can
        vanish or fall below G_MIN on the state space (fogen.frontend.gain_check)."""
        error, message = g_findings(g, states(n), precision.g_min)
        if error is not None:
            self.fail("g", error)
        return () if message is None else (str(SpecError(self.source, "g", message, self.line("g"))),)

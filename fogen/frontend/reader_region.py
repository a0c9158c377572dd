"""The spec reader's operating region (docs/method.md#operating-region): `_RegionReader`
reads region.x, region.r, region.estimates and region.guard into a RegionSpec (defaults
where not given), checks that every expression is real and smooth on that region
(fogen.frontend.domain), and warns when the simulation starts or tracks outside it.
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from fogen.core.errors import SpecError
from fogen.core.symbols import TIME, states
from fogen.frontend.domain import first_domain_problem, sampled_range
from fogen.frontend.reader_base import _ReaderBase, _show
from fogen.frontend.schema import (
    DEFAULT_REGION_D,
    DEFAULT_REGION_ESTIMATE,
    DEFAULT_REGION_R,
    DEFAULT_REGION_X,
    DesignSpec,
    RegionSpec,
    SimulationSpec,
    _REGION_ESTIMATES,
    _REGION_OPTIONAL,
    _num,
)


class _RegionReader(_ReaderBase):
    """region: the boxes of the states, the reference and the estimates; domain checks on them."""

    def interval(self, value: Any, path: str, what: str) -> tuple[sp.Rational, sp.Rational]:
        lo, hi = self.numbers(value, path, f"[lo, hi] for {what}", 2)
        if not lo < hi:
            self.fail(path, f"the interval of {what} needs lo < hi, got [{_num(lo)}, {_num(hi)}]")
        return lo, hi

    def region(self, value: Any, n: int, design: DesignSpec) -> RegionSpec:
        """The region's boxes, defaults where not given (schema.DEFAULT_REGION_*)."""
        sec = self.mapping(value, "region", (), _REGION_OPTIONAL) if value is not None else {}
        declared = []
        if "x" in sec:
            rows = self.sequence(sec["x"], "region.x", f"one [lo, hi] per state x_1..x_{n}", n)
            x = tuple(self.interval(row, f"region.x[{i}]", f"x{i + 1}") for i, row in enumerate(rows))
            declared.append("x")
        else:
            x = (DEFAULT_REGION_X,) * n
        if "r" in sec:
            r = self.interval(sec["r"], "region.r", "the reference r")
            declared.append("r")
            if not (x[0][0] <= r[0] and r[1] <= x[0][1]):
                self.fail("region.r", f"the reference range [{_num(r[0])}, {_num(r[1])}] must lie inside "
                                      f"region.x[0] = [{_num(x[0][0])}, {_num(x[0][1])}]: x1 tracks r")
        else:   # x1 tracks r: the default range of r is clipped into that of x1 (all of it if they miss)
            r = (max(DEFAULT_REGION_R[0], x[0][0]), min(DEFAULT_REGION_R[1], x[0][1]))
            if not r[0] < r[1]:
                r = x[0]
        est = self.mapping(sec.get("estimates", {}), "region.estimates", (), _REGION_ESTIMATES)
        boxes = {}
        for key, what in (("theta_v", "every theta_hat_{v,i} entry"), ("rho", "every rho_hat_i"), ("D", "D_hat")):
            if key in est:
                boxes[key] = self.interval(est[key], f"region.estimates.{key}", what)
                declared.append(f"estimates.{key}")
        D = boxes.get("D", (sp.Integer(0), design.D_max if design.D_max is not None else DEFAULT_REGION_D))
        if D[0] < 0:
            self.fail("region.estimates.D", f"D_hat is never negative (its law only grows it from D_hat(0) >= 0): "
                                            f"the interval must start at >= 0, got {_num(D[0])}")
        if design.D_max is not None and D[1] > design.D_max:
            self.fail("region.estimates.D", f"D_hat stays in [0, D_max = {_num(design.D_max)}] (projection): "
                                            f"the interval must end at <= D_max, got {_num(D[1])}")
        guard = self.flag(sec, "guard", "region.guard") if "guard" in sec else design.preset == "sampled"
        return RegionSpec(x=x, r=r, theta_v=boxes.get("theta_v", DEFAULT_REGION_ESTIMATE),
                          rho=boxes.get("rho", DEFAULT_REGION_ESTIMATE), D=D, declared=tuple(declared),
                          guard=guard)

    def domains(self, phi, g: sp.Expr, region: RegionSpec, simulation: SimulationSpec | None) -> None:
        """Every expression is real and smooth on the region (fogen.frontend.domain): phi_i and g on
        the box of the states, r and d on [0, t_end]."""
        where = "region.x" if "x" in region.declared else "region.x (the default box)"
        box = {x: (float(lo), float(hi)) for x, (lo, hi) in zip(states(len(region.x)), region.x)}
        fields = [(f"phi[{i}][{k}]", e) for i, row in enumerate(phi) for k, e in enumerate(row)] + [("g", g)]
        for path, expr in fields:
            problem = first_domain_problem(expr, box)
            if problem is not None:
                self.fail(path, f"{_show(expr)}: {problem.describe()} ({where}); declare region.x where "
                                "it holds")
        if simulation is not None:
            lo, hi = sampled_range(simulation.r, TIME, 0.0, float(simulation.t_end))
            x1 = region.x[0]
            if lo < float(x1[0]) or hi > float(x1[1]):
                self.fail("simulation.r", f"r(t) reaches [{lo:.4g}, {hi:.4g}] on [0, t_end], outside {where}[0] = "
                                          f"[{_num(x1[0])}, {_num(x1[1])}]: x1 tracks r, so the region must hold "
                                          "its target (widen region.x[0] or change r)")
            t_box = {TIME: (0.0, float(simulation.t_end))}
            for key in ("r", "d"):
                expr = getattr(simulation, key)
                problem = first_domain_problem(expr, t_box)
                if problem is not None:
                    self.fail(f"simulation.{key}", f"{_show(expr)}: {problem.describe()} (t in [0, t_end])")

    def region_warnings(self, region: RegionSpec, simulation: SimulationSpec | None) -> tuple[str, ...]:
        """x0 outside region.x: what the design promises does not cover the start."""
        if simulation is None:
            return ()
        outside = [f"x{i + 1}(0) = {_num(v)} not in [{_num(lo)}, {_num(hi)}]"
                   for i, (v, (lo, hi)) in enumerate(zip(simulation.x0, region.x)) if not lo <= v <= hi]
        found = []
        if outside:
            message = (f"the initial state is outside the operating region ({'; '.join(outside)}): what verify "
                       "checks does not cover the start; widen region.x or move x0")
            found.append(str(SpecError(self.source, "simulation.x0", message, self.line("simulation.x0"))))
        lo, hi = sampled_range(simulation.r, TIME, 0.0, float(simulation.t_end))
        if lo < float(region.r[0]) or hi > float(region.r[1]):
            message = (f"r(t) reaches [{lo:.4g}, {hi:.4g}] on [0, t_end], outside the operating region's "
                       f"r = [{_num(region.r[0])}, {_num(region.r[1])}]: declare region.r (inside region.x[0])")
            found.append(str(SpecError(self.source, "simulation.r", message, self.line("simulation.r"))))
        return tuple(found)

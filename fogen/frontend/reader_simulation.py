"""The spec reader's simulation and integrator sections: `_SimulationReader` reads
simulation (theta, d(t), r(t), x0, t_end, h, initial_estimates, noise through
fogen.frontend.noise.read_noise) into a SimulationSpec, and integrator (the controller's
sampling period h, the design horizon, the kernel tolerance; h defaults to simulation.h)
into an IntegratorSpec, with the limits of what fogen can build (schema).
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from fogen.core.symbols import TIME
from fogen.frontend.noise import read_noise
from fogen.frontend.reader_base import _ZERO_TEXT, _Field, _ReaderBase, _indexed
from fogen.frontend.schema import (
    DEFAULT_HORIZON_STEPS,
    DEFAULT_INTEGRATOR_TOL,
    MAX_SIMULATION_STEPS,
    InitialEstimates,
    IntegratorSpec,
    SimulationSpec,
    _INIT_OPTIONAL,
    _INTEGRATOR_OPTIONAL,
    _SIM_KEYS,
    _SIM_OPTIONAL,
    _num,
    integrator_design_problem,
)
from fogen.frontend.yaml_tree import shorten


class _SimulationReader(_ReaderBase):
    """simulation and integrator: what a run simulates and the controller's sampling period."""

    def simulation(self, value: Any, p: tuple[int, ...], q: tuple[int, ...]) -> SimulationSpec:
        sim = self.mapping(value, "simulation", _SIM_KEYS, _SIM_OPTIONAL)
        n = len(p)
        thetas = self.sequence(sim["theta"], "simulation.theta", f"theta_1..theta_{n}, one list each", n)
        t_end = self.positive(sim["t_end"], "simulation.t_end", "t_end")
        h = self.positive(sim["h"], "simulation.h", "the step h")
        if h > t_end:
            self.fail("simulation.h", f"the step h = {shorten(sim['h'].text)} is larger than "
                                      f"t_end = {shorten(sim['t_end'].text)}")
        if t_end / h > MAX_SIMULATION_STEPS:
            self.fail("simulation.h", f"t_end / h = {_num(t_end)} / {_num(h)} = {float(t_end / h):.3g} steps; "
                                      f"a simulation run takes at most {MAX_SIMULATION_STEPS:.0e} steps "
                                      "(it keeps every node in memory): increase h or shorten t_end")
        return SimulationSpec(
            theta=tuple(self.numbers(theta, f"simulation.theta[{i}]", f"theta_{i + 1}, p_{i + 1} = {pi}", pi)
                        for i, (theta, pi) in enumerate(zip(thetas, p))),
            d=self.signal(sim, "d", n),
            r=self.signal(sim, "r", n),
            x0=self.numbers(sim["x0"], "simulation.x0", f"x_1(0)..x_{n}(0)", n),
            t_end=t_end,
            h=h,
            initial_estimates=self.initial_estimates(sim.get("initial_estimates", {}), q),
            noise=read_noise(self, sim["noise"], n) if "noise" in sim else None,
        )

    def signal(self, sim: dict[str, Any], key: str, n: int) -> sp.Expr:
        """d(t) or r(t); 0 when absent."""
        if key not in sim:
            return sp.Integer(0)
        return self.expression(sim[key], f"simulation.{key}", _Field(key, (TIME,), n, allow_step=True))

    def initial_estimates(self, value: Any, q: tuple[int, ...]) -> InitialEstimates:
        """theta_hat_{v,i}(0), rho_hat(0), D_hat(0); zero where not given."""
        path = "simulation.initial_estimates"
        init = self.mapping(value, path, (), _INIT_OPTIONAL)
        n = len(q)
        zeros = [[_ZERO_TEXT] * qi for qi in q]
        theta_v = self.sequence(init.get("theta_v", zeros), f"{path}.theta_v", f"theta_hat_v1..theta_hat_v{n}", n)
        return InitialEstimates(
            theta_v=tuple(self.numbers(t, f"{path}.theta_v[{i}]", f"theta_hat_v{i + 1}(0), q_{i + 1} = {qi}", qi)
                          for i, (t, qi) in enumerate(zip(theta_v, q))),
            rho=self.numbers(init.get("rho", [_ZERO_TEXT] * (n - 1)), f"{path}.rho",
                             _indexed("rho_hat", n - 1), n - 1),
            D=self.number(init.get("D", _ZERO_TEXT), f"{path}.D"),
        )

    def integrator(self, value: Any, simulation: SimulationSpec | None, alpha: sp.Rational) -> IntegratorSpec | None:
        """The sampling period and design horizon of the fixed-memory integrator;
        None when the spec gives no sampling period at all (then only the
        expression functions are emitted)."""
        sec = self.mapping(value, "integrator", (), _INTEGRATOR_OPTIONAL) if value is not None else {}
        if "h" in sec:
            h = self.positive(sec["h"], "integrator.h", "the sampling period h")
        elif simulation is not None:
            h = simulation.h
        elif value is None:
            return None
        else:
            self.fail("integrator.h", "the controller's sampling period is needed: give integrator.h (or simulation.h)")
        horizon = (self.positive(sec["horizon"], "integrator.horizon", "the design horizon")
                   if "horizon" in sec else h * DEFAULT_HORIZON_STEPS)
        if horizon < h:
            self.fail("integrator.horizon", f"the design horizon {_num(horizon)} is shorter than one step "
                                            f"h = {_num(h)}")
        tol = (self.positive(sec["tol"], "integrator.tol", "the kernel tolerance")
               if "tol" in sec else sp.Rational(str(DEFAULT_INTEGRATOR_TOL)))
        problem = integrator_design_problem(alpha, h, horizon, tol)
        if problem is not None:
            self.fail(*problem)
        if simulation is not None and h != simulation.h:     # simulate, sweep and tune run simulation.h
            self.fail("integrator.h", f"the controller's sampling period h = {_num(h)} differs from simulation.h = "
                                      f"{_num(simulation.h)}: build would ship one and simulate, sweep and tune run "
                                      "the other; give one period (integrator.h defaults to simulation.h)")
        return IntegratorSpec(h=h, horizon=horizon, tol=tol)

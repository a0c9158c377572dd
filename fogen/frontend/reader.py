"""The spec reader: validates the plain YAML tree section by section into a PlantSpec
(types in fogen.frontend.schema). Expressions go through the whitelist parser of
fogen.frontend.expr; every problem raises a SpecError naming file, key and YAML line.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import re
from dataclasses import dataclass
from collections.abc import Mapping
from typing import Any, NoReturn

import sympy as sp

from fogen.core.errors import SpecError
from fogen.core.examples import not_a
from fogen.core.precision import Precision
from fogen.core.symbols import TIME, states
from fogen.frontend.domain import first_domain_problem, sampled_range
from fogen.frontend.expr import ExprError, UnknownNameError, constant_out_of_range, parse_expression, parse_number
from fogen.frontend.gain_check import g_findings
from fogen.frontend.noise import noise_dead_zone, noise_slope, noise_std, read_noise
from fogen.frontend.schema import (
    AUTO_LAYER_DIGITS,
    CHAIN_RULES,
    DEFAULT_HORIZON_STEPS,
    DEFAULT_INTEGRATOR_TOL,
    LAYER_RULES,
    LEAKAGE_KINDS,
    MAX_SIMULATION_STEPS,
    PRECISIONS,
    PRESETS,
    ROBUST_TERMS,
    DesignSpec,
    InitialEstimates,
    IntegratorSpec,
    LeakageSpec,
    PlantSpec,
    SimulationSpec,
    _DESIGN_KEYS,
    _DESIGN_OPTIONAL,
    _INIT_OPTIONAL,
    _INTEGRATOR_OPTIONAL,
    _ACTUATOR_KEYS,
    _ACTUATOR_OPTIONAL,
    _REGION_ESTIMATES,
    _REGION_OPTIONAL,
    DEFAULT_REGION_D,
    DEFAULT_REGION_ESTIMATE,
    DEFAULT_REGION_R,
    DEFAULT_REGION_X,
    RegionSpec,
    SATURATION_KINDS,
    ActuatorSpec,
    _LEAKAGE_OPTIONAL,
    _SIM_KEYS,
    _SIM_OPTIONAL,
    _TOP_KEYS,
    _TOP_OPTIONAL,
    _num,
    integrator_design_problem,
    leakage_problem,
    round_up,
)
from fogen.frontend.yaml_tree import TAG, Scalar, shorten


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*", re.ASCII)
_MAX_NAME = 40
_C_KEYWORDS = frozenset("""
    auto break case char const continue default do double else enum extern float for goto if
    inline int long register restrict return short signed sizeof static struct switch typedef
    union unsigned void volatile while _Alignas _Alignof _Atomic _Bool _Complex _Generic
    _Imaginary _Noreturn _Static_assert _Thread_local alignas alignof bool constexpr false
    nullptr static_assert thread_local true typeof typeof_unqual
""".split())
_STATE_NAME = re.compile(r"x([1-9][0-9]*)")
_PARENT = re.compile(r"(\[\d+\]|\.?[^.\[\]]+)$")   # last component of a dotted path
_INF_NAN = re.compile(r"[-+]?\.?(inf|nan)", re.IGNORECASE)


# --- validation -------------------------------------------------------------------------

@dataclass(frozen=True)
class _Field:
    """What one expression field may contain, and how messages name it."""

    label: str                          # "phi_2", "g", "d"
    variables: tuple[sp.Symbol, ...]    # the names it may use
    n: int                              # number of states
    allow_step: bool = False            # U(...) allowed (d and r only)
    strict_feedback: bool = False       # phi_i: x_j with i < j <= n breaks strict feedback

    def unknown_name(self, name: str) -> str:
        """The message for a name outside this field's variables."""
        allowed = ", ".join(str(v) for v in self.variables)
        state = _STATE_NAME.fullmatch(name)
        if state and int(state.group(1)) > self.n:
            return f"'{name}' is not a state: the plant has n = {self.n} states ({_state_list(self.n)})"
        if state and self.strict_feedback:
            return f"{name} violates strict feedback: {self.label} may use {allowed} only"
        if state:
            return f"{self.label} cannot depend on the state: it may use {allowed} only"
        if name == "t" and TIME not in self.variables:
            return f"t is not allowed in {self.label}: the plant is time-invariant; t may appear only in d and r"
        return f"unknown name '{shorten(name)}': {self.label} may use {allowed}"


class _Reader:
    """Validates the plain tree section by section; the first problem raises SpecError."""

    def __init__(self, source: str, lines: dict[str, int], root_line: int,
                 overridden: Mapping[str, str] | None = None):
        self.source = source
        self.lines = lines
        self.root_line = root_line
        self.overridden = dict(overridden or {})   # dotted path -> where its value came from ("option --t-end")
        self.values: list[tuple[str, sp.Expr]] = []  # every number and expression read, for the precision check

    # -- plumbing --

    def line(self, path: str) -> int:
        """The YAML line of `path`, or of its nearest recorded parent."""
        while path not in self.lines:
            parent = _PARENT.sub("", path, count=1)
            if not path or parent == path:
                return self.root_line
            path = parent
        return self.lines[path]

    def fail(self, path: str, message: str, at: str | None = None) -> NoReturn:
        """SpecError for the key `path`, located at `at` (default the key itself; e.g. a missing
        key at the key that asks for it): its YAML line, or its origin when overridden."""
        where = path if at is None else at
        origin = self.origin(where)
        if origin is not None:      # an overridden value has no YAML line: say where it came from
            raise SpecError(self.source, f"{path} ({origin})", message)
        if self.overridden:
            message += f" (with {', '.join(sorted(set(self.overridden.values())))})"
        raise SpecError(self.source, path, message, self.line(where))

    def origin(self, path: str) -> str | None:
        """Where the value at `path` (or at an overridden parent of it) came from, if overridden."""
        for over, origin in self.overridden.items():
            if path == over or path.startswith((over + ".", over + "[")):
                return origin
        return None

    def mapping(self, value: Any, path: str, required: tuple[str, ...],
                optional: tuple[str, ...]) -> dict[str, Any]:
        """A mapping with exactly the known keys: all required ones, no unknown ones."""
        if not isinstance(value, dict):
            self.fail(path, f"expected a mapping with keys {', '.join(required + optional)}, got {_kind(value)}")
        known = required + optional
        for key in value:
            if key not in known:
                close = difflib.get_close_matches(key, known, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                allowed = ", ".join(known)
                self.fail(_join(path, key), f"unknown key '{shorten(key)}'{hint}; allowed here: {allowed}")
        for key in required:
            if key not in value:
                self.fail(_join(path, key), "required key is missing")
        return value

    def sequence(self, value: Any, path: str, what: str, length: int | None = None) -> list[Any]:
        if not isinstance(value, list):
            self.fail(path, f"expected a list ({what}), got {_kind(value)}")
        if length is not None and len(value) != length:
            self.fail(path, f"expected {length} value{'s' * (length != 1)} ({what}), got {len(value)}")
        return value

    def scalar(self, value: Any, path: str, what: str) -> Scalar:
        if not isinstance(value, Scalar) or value.kind in ("null", "bool"):
            self.fail(path, f"expected {what}, got {_kind(value)}")
        return value

    def number(self, value: Any, path: str) -> sp.Rational:
        """An exact Rational from the scalar's text: 0.95, -2, 1e-3, 10/7."""
        text = self.scalar(value, path, "a number").text
        if _INF_NAN.fullmatch(text.strip()):
            self.fail(path, f"expected a finite number, got '{text}'")
        try:
            value = parse_number(text)
            self.values.append((path, value))
            return value
        except UnknownNameError:
            self.fail(path, f"expected a number such as 0.5, 2, 1e-3 or 10/7, got '{shorten(text)}'")
        except ExprError as exc:
            self.fail(path, f"expected a number such as 0.5, 2, 1e-3 or 10/7, got '{shorten(text)}' ({exc})")

    def positive(self, value: Any, path: str, what: str) -> sp.Rational:
        number = self.number(value, path)
        if number <= 0:
            self.fail(path, f"{what} must be > 0, got {value.text}")
        return number

    def numbers(self, value: Any, path: str, what: str, length: int) -> tuple[sp.Rational, ...]:
        items = self.sequence(value, path, what, length)
        return tuple(self.number(item, f"{path}[{k}]") for k, item in enumerate(items))

    def gains(self, value: Any, path: str, symbol: str, length: int) -> tuple[sp.Rational, ...]:
        """`length` positive numbers symbol_1..symbol_length (c, lambda)."""
        items = self.sequence(value, path, _indexed(symbol, length), length)
        return tuple(self.positive(item, f"{path}[{k}]", f"{symbol}_{k + 1}") for k, item in enumerate(items))

    def choice(self, value: Any, path: str, choices: tuple[str, ...]) -> str:
        text = self.scalar(value, path, f"one of {', '.join(choices)}").text
        if text not in choices:
            self.fail(path, f"expected one of {', '.join(choices)}, got '{shorten(text)}'")
        return text

    def option(self, section: dict[str, Any], key: str, path: str, choices: tuple[str, ...]) -> str:
        """An optional choice; the first of `choices` is the default."""
        return self.choice(section[key], path, choices) if key in section else choices[0]

    def expression(self, value: Any, path: str, field: _Field) -> sp.Expr:
        text = self.scalar(value, path, "an expression (a string or a number)").text
        names = {str(v): v for v in field.variables}
        try:
            expr = parse_expression(text, names, allow_step=field.allow_step)
            self.values.append((path, expr))
            return expr
        except UnknownNameError as exc:
            self.fail(path, field.unknown_name(exc.name))
        except ExprError as exc:
            self.fail(path, str(exc))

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
        design = self.boundary_layer(noise_dead_zone(self, design, simulation), alpha, integrator, simulation)
        problem = leakage_problem(alpha, integrator.h if integrator else None, design)
        if problem is not None:
            self.fail(*problem)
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

    # -- the operating region (docs/method.md#operating-region) --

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

    def precision_range(self, precision: Precision) -> None:
        """Every number and constant of the spec is finite in the build's precision
        (the C prints it as a literal or receives it as a value of that type)."""
        for path, value in self.values:
            problem = constant_out_of_range(value, precision)
            if problem is not None:
                self.fail(path, problem)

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

    def actuator(self, value: Any) -> ActuatorSpec | None:
        """actuator: {u_max, rate_max}; None when absent (an actuator that delivers any u)."""
        if value is None:
            return None
        sec = self.mapping(value, "actuator", _ACTUATOR_KEYS, _ACTUATOR_OPTIONAL)
        u_max = self.positive(sec["u_max"], "actuator.u_max", "the actuator limit u_max")
        rate = (self.positive(sec["rate_max"], "actuator.rate_max", "the rate limit rate_max")
                if "rate_max" in sec else None)
        return ActuatorSpec(u_max=u_max, rate_max=rate)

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

    # -- design: deployable modifications (docs/method.md#deployable-modifications) --

    def modifications(self, design: dict[str, Any], eps_min: sp.Rational) -> dict[str, Any]:
        """preset, boundary_layer, D_max, leakage, dead_zone; the DesignSpec fields they set.
        A preset gives defaults; a key written in the design overrides them. boundary_layer: auto
        is resolved once the sampling period is known (see `boundary_layer`)."""
        preset = self.option(design, "preset", "design.preset", PRESETS)
        D_max = self.positive(design["D_max"], "design.D_max", "the bound D_max of D_hat") if "D_max" in design else None
        layer = design.get("boundary_layer", _ADAPTIVE_TEXT if preset == "sampled" else None)
        out: dict[str, Any] = dict(preset=preset, D_max=D_max, boundary_layer=None)
        if preset == "sampled" and D_max is None:
            self.fail("design.D_max", "preset sampled needs D_max, the bound the projection keeps D_hat in "
                      "(at least the disturbance bound you design for)", at="design.preset")
        if layer is not None:
            if "eps_min" in design:
                self.fail("design.boundary_layer", "give either boundary_layer or eps_min (the same floor of "
                                                   "epsilon), not both")
            rule = layer.text.strip() if isinstance(layer, Scalar) and layer.kind == "str" else None
            if rule in LAYER_RULES:
                if D_max is None:
                    self.fail("design.boundary_layer", f"boundary_layer: {rule} needs design.D_max (the rule "
                                                       "eps_inf = D_max h^alpha / (lambda*/2 - (c_1+...+c_n) h^alpha) "
                                                       "uses it)")
                out.update(boundary_layer=rule)
            else:
                number = self.number(self.scalar(layer, "design.boundary_layer", "auto, adaptive or a number"),
                                     "design.boundary_layer")
                if number <= 0:
                    self.fail("design.boundary_layer", f"the boundary layer eps_inf must be > 0, got {layer.text}")
                out.update(boundary_layer="fixed", eps_min=number)
        auto = isinstance(design.get("dead_zone"), Scalar) and design["dead_zone"].text.strip() == "auto"
        dead_zone = "auto" if auto else self.flag(design, "dead_zone", "design.dead_zone")   # auto: resolved later
        if dead_zone is True and out["boundary_layer"] is None and eps_min <= 0:
            self.fail("design.dead_zone", "the dead zone |z_n| <= eps needs a boundary layer "
                                          "(design.boundary_layer or preset: sampled): without one eps(t) -> 0")
        out.update(dead_zone=dead_zone, leakage=self.leakage(design.get("leakage")))
        return out

    def saturation(self, design: dict[str, Any], preset: str, actuator: ActuatorSpec | None) -> dict[str, Any]:
        """design.saturation and design.aux_gain (docs/method.md#actuator-limits): with actuator.u_max
        the default is auxiliary under preset: sampled, else clip; without it neither key is allowed."""
        if "saturation" in design:
            kind = self.choice(design["saturation"], "design.saturation", SATURATION_KINDS)
            if actuator is None:
                self.fail("design.saturation", f"saturation: {kind} needs the actuator's limit: give actuator.u_max")
        elif actuator is not None:
            kind = "auxiliary" if preset == "sampled" else "clip"
        else:
            kind = None
        gain = None
        if "aux_gain" in design:
            gain = self.positive(design["aux_gain"], "design.aux_gain", "the auxiliary system's gain aux_gain")
            if kind != "auxiliary":
                self.fail("design.aux_gain", "aux_gain is the gain of the anti-windup auxiliary system: it needs "
                                             "design.saturation: auxiliary (and actuator.u_max)")
        return dict(saturation=kind, aux_gain=gain)

    def flag(self, section: dict[str, Any], key: str, path: str) -> bool:
        """An optional boolean (default false)."""
        if key not in section:
            return False
        value = section[key]
        if not isinstance(value, Scalar) or value.kind != "bool":
            self.fail(path, f"expected true or false, got {_kind(value)}")
        return value.text.strip().lower() in ("true", "yes", "on")

    def leakage(self, value: Any) -> LeakageSpec:
        if value is None:
            return LeakageSpec()
        sec = self.mapping(value, "design.leakage", (), _LEAKAGE_OPTIONAL)
        sigmas = {}
        for key in ("sigma_theta", "sigma_rho", "sigma_D"):
            if key in sec:
                path = f"design.leakage.{key}"
                sigma = self.number(sec[key], path)
                if sigma < 0:
                    self.fail(path, f"the leakage rate {key} must be >= 0, got {sec[key].text}")
                sigmas[key] = sigma
        kind = self.option(sec, "kind", "design.leakage.kind", LEAKAGE_KINDS)
        return LeakageSpec(**sigmas, kind=kind)

    def boundary_layer(self, design: DesignSpec, alpha: sp.Rational,
                       integrator: IntegratorSpec | None, simulation: SimulationSpec | None = None) -> DesignSpec:
        """Resolve boundary_layer: auto | adaptive, eps_inf = D_max h^a / (mu lambda* - k0 h^a), rounded up
        (docs/method.md#boundary-layer); the sampling period h is the integrator's. With measurement
        noise (simulation.noise.std), at least the noise-aware layer (fogen.frontend.noise.noise_slope)."""
        rule = design.boundary_layer
        if rule not in LAYER_RULES:
            return design
        if integrator is None:
            self.fail("design.boundary_layer", f"boundary_layer: {rule} needs the sampling period: "
                                               "give integrator.h (or simulation.h)")
        from fogen.fractional.stability import auto_boundary_layer

        k0 = float(sum(design.c))
        try:
            eps_inf = auto_boundary_layer(float(alpha), float(integrator.h), float(design.D_max), k0)
        except ValueError as exc:
            self.fail("design.boundary_layer", f"boundary_layer: {rule} at h = {integrator.h}: {exc}")
        std = noise_std(simulation)
        if std is not None:
            eps_inf = max(eps_inf, float(design.D_max) / noise_slope(design.c, std, float(design.D_max)))
        return dataclasses.replace(design, eps_min=round_up(eps_inf, AUTO_LAYER_DIGITS))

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

    # -- g --

    def g_warnings(self, g: sp.Expr, n: int, precision: Precision) -> tuple[str, ...]:
        """Error if g is identically zero or a constant below G_MIN; a warning if it can
        vanish or fall below G_MIN on the state space (fogen.frontend.gain_check)."""
        error, message = g_findings(g, states(n), precision.g_min)
        if error is not None:
            self.fail("g", error)
        return () if message is None else (str(SpecError(self.source, "g", message, self.line("g"))),)


_EMPTY: list[Any] = []
_ZERO_TEXT = Scalar("0", TAG + "int")
_ADAPTIVE_TEXT = Scalar("adaptive", TAG + "str")   # the sampled preset's layer (docs/method.md#presets)


# --- helpers ----------------------------------------------------------------------------

def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _kind(value: Any) -> str:
    """How a value reads in a message: 'a mapping', 'a list', "'abc'", 'nothing (null)'."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value.kind == "null":
        return "nothing (null)"
    if value.kind == "bool":
        return f"the boolean '{value.text}'"
    return f"'{shorten(value.text)}'"


def _show(expr: sp.Expr) -> str:
    return shorten(str(expr))


def _state_list(n: int) -> str:
    return ", ".join(str(x) for x in states(n))


def _indexed(symbol: str, count: int) -> str:
    """'c_1..c_3', 'lambda_1', or 'no rho_hat when n = 1' for count 0."""
    if count == 0:
        return f"no {symbol} when n = 1"
    return f"{symbol}_1" if count == 1 else f"{symbol}_1..{symbol}_{count}"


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

"""SWEEP.yaml and SPACE.yaml -> typed configs; every error is one located line.

Both files are validated against the plant spec they are used with (index
ranges, positivity of gains). Errors read `file:line: key: message` (SpecError,
exit status 2), like the spec's own (the YAML-with-lines machinery of
fogen/frontend/yaml_tree.py and the spec's reader are reused).

SWEEP.yaml (`fogen sweep SPEC --over SWEEP.yaml`):

    sampling: lhs            # grid | random | lhs                               (required)
    N: 200                   # number of cases; random and lhs only (a grid's size is its product)
    seed: 1                  # integer >= 0, default 0 (random and lhs)
    t_end: 20                # horizon [s] of every run, default the spec's simulation.t_end
    metrics: [z1_last_quarter, tv_u_rate, sup_u, sup_est, diverged_at, chatter_onset]
                             # default all; diverged_at is always recorded
    mode: sampled            # sampled (default: the shipped <name>_step, u held between samples) | joint
                             # (plant and controller integrated together); fogen.simulation.simulate
    chatter:                 # chatter_onset: first t >= after at which the TV(u)/s over the
      threshold: 100         #   last `window` seconds exceeds `threshold` (defaults shown)
      window: 1.0
      after: 0
    parameters:              # quantity -> values (names: fogen/sweep/quantities.py)
      theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}
      x0[0]: {distribution: normal, mean: 0.5, sd: 0.1}
      eta: {distribution: loguniform, low: 1, high: 16}
      c[0]: {grid: {low: 10, high: 50, num: 5}}                 # 10, 20, ..., 50
      a: {grid: {low: 0.1, high: 10, num: 3, spacing: log}}    # 0.1, 1, 10
      h: [0.01, 0.005]                                          # a list: these values

    Names with brackets are plain YAML keys in block style (as above); inside a flow
    mapping `{...}` quote them: {"theta[0][0]": [1, 2]}.
    A list or a grid is a finite set: the grid's axis under `sampling: grid`, a uniform
    choice among the values under random, a stratified choice under lhs. Distributions
    are for random and lhs only. Gains and h (c, Gamma, lambda, eta, a, D_max, h) must be > 0:
    a normal distribution is refused for them (use loguniform, or uniform with low > 0).
    Gains are set at run time on one runtime-gain build per h (docs/method.md#runtime-gains):
    a sweep over gains needs no rebuild.

Metrics (fogen/simulation/metrics.py; "last quarter" = t >= 3/4 t_end):
    z1_last_quarter  max |z1| over the last quarter            (NaN if the run diverged)
    tv_u_rate        total variation of u per second, last quarter   (NaN if diverged)
    sup_u            max |u| over the run
    sup_est          max |estimate| over the run, one column per estimate (sup_est.<name>)
    diverged_at      time the simulator stopped the run (non-finite or |x| > 1e8); NaN if not
    chatter_onset    see `chatter`; NaN if the rate never exceeds the threshold

SPACE.yaml (`fogen tune SPEC --space SPACE.yaml --trials N`):

    seed: 1                  # optuna TPE seed, default 0
    t_end: 20                # horizon of every run, default the spec's
    mode: sampled            # as in SWEEP.yaml
    search:                  # design quantities (c, Gamma, lambda, eta, a, D_max, h) to tune
      c[0]: {low: 5, high: 60, log: true}     # a float range (log: sample log-uniformly)
      eta: {low: 0.5, high: 16, log: true}
      h: {choices: [0.01, 0.005]}             # a categorical choice
    robustness:              # the small sweep every trial is scored on (same samples each trial);
      sampling: lhs          #   same keys as SWEEP.yaml (sampling, N, seed, parameters);
      N: 8                   #   absent: the spec's nominal case only
      seed: 3
      parameters:
        theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}
    objective:               # per sample: tracking * z1_last_quarter + tv_u * tv_u_rate + sup_u * sup_u,
      tracking: 1.0          #   or `divergence` if the run diverged (or the trial's gains were refused);
      tv_u: 1.0e-5           #   then the mean (or max) over the samples (defaults: 1, 0, 0, 1000, mean)
      sup_u: 0
      divergence: 1000
      aggregate: mean        # mean | max
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

from fogen.core.errors import SpecError
from fogen.core.examples import not_a
from fogen.frontend.spec import PlantSpec, _Reader, read_text_file
from fogen.frontend.yaml_tree import Scalar, Tree, compose
from fogen.sweep.quantities import Quantity, QuantityError, parse_quantity
from fogen.sweep.sampling import MAX_CASES, SAMPLINGS, Domain, grid_size

METRICS = ("z1_last_quarter", "tv_u_rate", "sup_u", "sup_est", "diverged_at", "chatter_onset")
MODES = ("sampled", "joint")          # fogen.simulation.simulate's modes; sampled is the default
AGGREGATES = ("mean", "max")
SPACINGS = ("linear", "log")
DISTRIBUTIONS = ("uniform", "loguniform", "normal")
_MAX_CHARS = 1_000_000
_MAX_GRID_NUM = 100_000
_NORMAL_REACH = 9                     # a normal draw lies within 9 sd of the mean (its ppf of a double in (0, 1))

_SWEEP_KEYS = ("sampling", "parameters")
_SWEEP_OPTIONAL = ("N", "seed", "t_end", "metrics", "chatter", "mode")
_ROBUST_KEYS = ("sampling", "parameters")
_ROBUST_OPTIONAL = ("N", "seed")
_SPACE_KEYS = ("search",)
_SPACE_OPTIONAL = ("seed", "t_end", "robustness", "objective", "mode")
_OBJECTIVE_OPTIONAL = ("tracking", "tv_u", "sup_u", "divergence", "aggregate")
_CHATTER_OPTIONAL = ("threshold", "window", "after")


@dataclass(frozen=True)
class Parameter:
    """One swept quantity and where its values come from."""

    quantity: Quantity
    domain: Domain

    @property
    def name(self) -> str:
        return self.quantity.name


@dataclass(frozen=True)
class Chatter:
    """chatter_onset = first t >= after with TV(u) over (t - window, t] / window > threshold.
    The default threshold: u switching by 1 at every step of h = 0.01 varies by 100 per
    second (fogen/study/paper.py's SMOOTH_TV = 10 is for the last quarter's mean rate; the
    start-up transient of Example 1 reaches ~30 per second over a 1 s window)."""

    threshold: float = 100.0
    window: float = 1.0
    after: float = 0.0


@dataclass(frozen=True)
class Sampling:
    """How the cases are drawn: grid | random | lhs, N (None for a grid), seed."""

    parameters: tuple[Parameter, ...]
    method: str
    n: int | None
    seed: int

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def size(self) -> int:
        return grid_size([p.domain for p in self.parameters]) if self.method == "grid" else int(self.n)

    def cases(self) -> list[dict[str, float]]:
        from fogen.sweep.sampling import sample

        return sample(self.names, [p.domain for p in self.parameters], self.method, self.n, self.seed)

    @property
    def grid_axes(self) -> tuple[Parameter, ...]:
        """The parameters with more than one value of a grid (for heat maps)."""
        if self.method != "grid":
            return ()
        return tuple(p for p in self.parameters if len(p.domain.values) > 1)


@dataclass(frozen=True)
class SweepConfig:
    source: str
    sampling: Sampling
    t_end: float | None
    metrics: tuple[str, ...]
    chatter: Chatter
    mode: str = "sampled"


@dataclass(frozen=True)
class SearchParameter:
    """One tuned design quantity: a float range (optionally log) or categorical choices."""

    quantity: Quantity
    low: float = math.nan
    high: float = math.nan
    log: bool = False
    choices: tuple[float, ...] = ()

    @property
    def name(self) -> str:
        return self.quantity.name


@dataclass(frozen=True)
class Objective:
    tracking: float = 1.0
    tv_u: float = 0.0
    sup_u: float = 0.0
    divergence: float = 1000.0
    aggregate: str = "mean"


@dataclass(frozen=True)
class SpaceConfig:
    source: str
    search: tuple[SearchParameter, ...]
    robustness: Sampling | None
    objective: Objective
    seed: int
    t_end: float | None
    mode: str = "sampled"


def load_sweep(path: str | os.PathLike[str], spec: PlantSpec) -> SweepConfig:
    source = os.fspath(path)
    return parse_sweep(read_text_file(source, "sweep", _MAX_CHARS), spec, source)


def load_space(path: str | os.PathLike[str], spec: PlantSpec) -> SpaceConfig:
    source = os.fspath(path)
    return parse_space(read_text_file(source, "space", _MAX_CHARS), spec, source)


def parse_sweep(text: str, spec: PlantSpec, source: str = "<string>") -> SweepConfig:
    reader, data = _open(text, source, "sampling, parameters", "sweep config")
    return reader.sweep(data, spec)


def parse_space(text: str, spec: PlantSpec, source: str = "<string>") -> SpaceConfig:
    reader, data = _open(text, source, "search", "tuning space")
    return reader.space(data, spec)


def _open(text: str, source: str, keys: str, kind: str) -> tuple[_ConfigReader, Any]:
    if len(text) > _MAX_CHARS:
        raise SpecError(source, "", f"file is too large ({len(text)} characters; at most {_MAX_CHARS})")
    root = compose(text, source)
    if root is None:
        raise SpecError(source, "", f"file is empty: expected a mapping with keys {keys}", 1)
    tree = Tree(source)
    data = tree.plain(root, "", 0)
    if not_a(kind, data):                 # a file of another kind (a spec given as --over)
        raise SpecError(source, "", not_a(kind, data), root.start_mark.line + 1)
    return _ConfigReader(source, tree.lines, root.start_mark.line + 1), data


class _ConfigReader(_Reader):
    """The spec reader's plumbing (located failures, mappings, numbers) for sweep files."""

    # -- scalars --

    def real(self, value: Any, path: str) -> float:
        return float(self.number(value, path))

    def integer(self, value: Any, path: str, low: int, what: str) -> int:
        number = self.number(value, path)
        if not number.is_integer or number < low:
            self.fail(path, f"{what} must be an integer >= {low}, got {value.text}")
        return int(number)

    def flag(self, value: Any, path: str) -> bool:
        if not isinstance(value, Scalar) or value.kind != "bool":
            self.fail(path, f"expected true or false, got {_describe(value)}")
        return value.text.lower() in ("true", "yes", "on", "y")

    def span(self, value: float, path: str, what: str) -> None:
        if not math.isfinite(value):      # the width (or reach) of a range: its draws would be inf
            self.fail(path, f"{what} overflows a double (more than 1.8e308): narrow the range")

    def quantity(self, name: str, path: str, spec: PlantSpec) -> Quantity:
        try:
            return parse_quantity(name, spec)
        except QuantityError as exc:
            self.fail(path, str(exc))

    def checked(self, value: float, path: str, quantity: Quantity, what: str) -> float:
        if quantity.positive and not value > 0:
            self.fail(path, f"{what} of {quantity.name} must be > 0 (a gain or a step), got {value:g}")
        return value

    # -- SWEEP.yaml --

    def sweep(self, data: Any, spec: PlantSpec) -> SweepConfig:
        top = self.mapping(data, "", _SWEEP_KEYS, _SWEEP_OPTIONAL)
        t_end = self.t_end(top, spec)
        sampling = self.sampling(top, "", spec, t_end)
        metrics = self.metrics(top["metrics"]) if "metrics" in top else METRICS
        chatter = self.chatter(top["chatter"]) if "chatter" in top else Chatter()
        return SweepConfig(self.source, sampling, t_end, metrics, chatter, self.option(top, "mode", "mode", MODES))

    def t_end(self, top: dict, spec: PlantSpec) -> float | None:
        if "t_end" not in top:
            if spec.simulation is None:
                self.fail("t_end", f"the spec {spec.source} has no simulation section: give t_end here")
            return None
        return float(self.positive(top["t_end"], "t_end", "t_end"))

    def sampling(self, top: dict, prefix: str, spec: PlantSpec, t_end: float | None) -> Sampling:
        def at(key: str) -> str:
            return f"{prefix}.{key}" if prefix else key

        method = self.choice(top["sampling"], at("sampling"), SAMPLINGS)
        raw = top["parameters"]
        if not isinstance(raw, dict) or not raw:
            self.fail(at("parameters"), "expected a non-empty mapping: quantity -> values")
        horizon = t_end if t_end is not None else float(spec.simulation.t_end) if spec.simulation else math.inf
        parameters = tuple(self.parameter(name, value, at(f"parameters.{name}"), spec, method, horizon)
                           for name, value in raw.items())
        if method == "grid":
            if "N" in top:
                self.fail(at("N"), "N is not used with sampling: grid (the grid's size is the product of its axes)")
            size = grid_size([p.domain for p in parameters])
            if size > MAX_CASES:
                self.fail(at("parameters"), f"the grid has {size} cases (at most {MAX_CASES})")
            n = None
        else:
            if "N" not in top:
                self.fail(at("N"), f"required key is missing: the number of cases for sampling: {method}")
            n = self.integer(top["N"], at("N"), 1, "N")
            if n > MAX_CASES:
                self.fail(at("N"), f"N = {n} is too large (at most {MAX_CASES})")
        seed = self.integer(top["seed"], at("seed"), 0, "seed") if "seed" in top else 0
        return Sampling(parameters, method, n, seed)

    def parameter(self, name: str, value: Any, path: str, spec: PlantSpec, method: str,
                  horizon: float) -> Parameter:
        quantity = self.quantity(name, path, spec)
        if isinstance(value, list):
            if not value:
                self.fail(path, "the list of values is empty")
            values = tuple(self.checked(self.real(v, f"{path}[{k}]"), f"{path}[{k}]", quantity, "a value")
                           for k, v in enumerate(value))
            domain = Domain("choices", values=values)
        elif isinstance(value, dict) and "grid" in value:
            self.mapping(value, path, ("grid",), ())
            domain = self.grid(value["grid"], f"{path}.grid", quantity)
        elif isinstance(value, dict) and "distribution" in value:
            if method == "grid":
                self.fail(path, "a distribution cannot be gridded: give a list or {grid: {low, high, num}} "
                                "with sampling: grid, or use sampling: random | lhs")
            domain = self.distribution(value, path, quantity)
        else:
            self.fail(path, "expected a list of values, {grid: {low, high, num}} or "
                            "{distribution: uniform | loguniform | normal, ...}, got " + _describe(value))
        if quantity.kind == "h":
            top = max(domain.values) if domain.finite else domain.high
            if top > horizon:
                self.fail(path, f"the step h = {top:g} is larger than t_end = {horizon:g}")
        return Parameter(quantity, domain)

    def grid(self, value: Any, path: str, quantity: Quantity) -> Domain:
        grid = self.mapping(value, path, ("low", "high", "num"), ("spacing",))
        low = self.checked(self.real(grid["low"], f"{path}.low"), f"{path}.low", quantity, "low")
        high = self.real(grid["high"], f"{path}.high")
        if not high >= low:
            self.fail(f"{path}.high", f"high = {high:g} is below low = {low:g}")
        self.span(high - low, f"{path}.high", "high - low")
        num = self.integer(grid["num"], f"{path}.num", 1, "num")
        if num > _MAX_GRID_NUM:
            self.fail(f"{path}.num", f"num = {num} is too large (at most {_MAX_GRID_NUM})")
        spacing = self.option(grid, "spacing", f"{path}.spacing", SPACINGS)
        if num == 1 and high != low:
            self.fail(f"{path}.num", "num = 1 needs low = high")
        if spacing == "log" and not low > 0:
            self.fail(f"{path}.low", f"a log grid needs low > 0, got {low:g}")
        values = _linspace(low, high, num) if spacing == "linear" else _geomspace(low, high, num)
        return Domain("choices", values=values)

    def distribution(self, value: dict, path: str, quantity: Quantity) -> Domain:
        kind = self.choice(value["distribution"], f"{path}.distribution", DISTRIBUTIONS)
        if kind == "normal":
            sec = self.mapping(value, path, ("distribution", "mean", "sd"), ())
            if quantity.positive:
                self.fail(f"{path}.distribution", f"{quantity.name} must stay > 0 but a normal distribution "
                                                  "can be <= 0: use loguniform, or uniform with low > 0")
            mean = self.real(sec["mean"], f"{path}.mean")
            sd = float(self.positive(sec["sd"], f"{path}.sd", "sd"))
            self.span(abs(mean) + _NORMAL_REACH * sd, f"{path}.sd", f"|mean| + {_NORMAL_REACH} sd")
            return Domain("normal", mean=mean, sd=sd)
        sec = self.mapping(value, path, ("distribution", "low", "high"), ())
        low = self.real(sec["low"], f"{path}.low")
        high = self.real(sec["high"], f"{path}.high")
        if not high > low:
            self.fail(f"{path}.high", f"high = {high:g} must be above low = {low:g}")
        self.span(high - low, f"{path}.high", "high - low")
        if kind == "loguniform" and not low > 0:
            self.fail(f"{path}.low", f"loguniform needs low > 0, got {low:g}")
        self.checked(low, f"{path}.low", quantity, "low")
        return Domain(kind, low=low, high=high)

    def metrics(self, value: Any) -> tuple[str, ...]:
        items = self.sequence(value, "metrics", "metric names: " + ", ".join(METRICS))
        if not items:
            self.fail("metrics", "the list is empty: name at least one of " + ", ".join(METRICS))
        out = []
        for k, item in enumerate(items):
            name = self.choice(item, f"metrics[{k}]", METRICS)
            if name in out:
                self.fail(f"metrics[{k}]", f"'{name}' is listed twice")
            out.append(name)
        if "diverged_at" not in out:
            out.append("diverged_at")
        return tuple(out)

    def chatter(self, value: Any) -> Chatter:
        sec = self.mapping(value, "chatter", (), _CHATTER_OPTIONAL)
        default = Chatter()
        after = self.real(sec["after"], "chatter.after") if "after" in sec else default.after
        if after < 0:
            self.fail("chatter.after", f"must be >= 0, got {after:g}")
        return Chatter(
            threshold=float(self.positive(sec["threshold"], "chatter.threshold", "the threshold"))
            if "threshold" in sec else default.threshold,
            window=float(self.positive(sec["window"], "chatter.window", "the window"))
            if "window" in sec else default.window,
            after=after)

    # -- SPACE.yaml --

    def space(self, data: Any, spec: PlantSpec) -> SpaceConfig:
        top = self.mapping(data, "", _SPACE_KEYS, _SPACE_OPTIONAL)
        t_end = self.t_end(top, spec)
        raw = top["search"]
        if not isinstance(raw, dict) or not raw:
            self.fail("search", "expected a non-empty mapping: design quantity -> {low, high[, log]} or {choices}")
        search = tuple(self.search(name, value, f"search.{name}", spec, t_end) for name, value in raw.items())
        robustness = None
        if "robustness" in top:
            sec = self.mapping(top["robustness"], "robustness", _ROBUST_KEYS, _ROBUST_OPTIONAL)
            robustness = self.sampling(sec, "robustness", spec, t_end)
            tuned = {p.name for p in search}
            for p in robustness.parameters:
                if p.name in tuned:
                    self.fail(f"robustness.parameters.{p.name}", f"{p.name} is tuned in `search`: "
                                                                 "it cannot also be swept for robustness")
        objective = self.objective(top["objective"]) if "objective" in top else Objective()
        seed = self.integer(top["seed"], "seed", 0, "seed") if "seed" in top else 0
        return SpaceConfig(self.source, search, robustness, objective, seed, t_end,
                           self.option(top, "mode", "mode", MODES))

    def search(self, name: str, value: Any, path: str, spec: PlantSpec, t_end: float | None) -> SearchParameter:
        quantity = self.quantity(name, path, spec)
        if not quantity.design:
            self.fail(path, f"{name} is not a design quantity: search may tune c[i], Gamma[i], lambda[i], "
                            "eta, a, D_max and h (sweep plant quantities under `robustness`)")
        horizon = t_end if t_end is not None else float(spec.simulation.t_end) if spec.simulation else math.inf
        if isinstance(value, dict) and "choices" in value:
            sec = self.mapping(value, path, ("choices",), ())
            items = self.sequence(sec["choices"], f"{path}.choices", "values to choose from")
            if not items:
                self.fail(f"{path}.choices", "the list is empty")
            choices = tuple(self.checked(self.real(v, f"{path}.choices[{k}]"), f"{path}.choices[{k}]",
                                         quantity, "a choice") for k, v in enumerate(items))
            if len(set(choices)) != len(choices):
                self.fail(f"{path}.choices", "the choices repeat a value")
            if quantity.kind == "h" and max(choices) > horizon:
                self.fail(path, f"the step h = {max(choices):g} is larger than t_end = {horizon:g}")
            return SearchParameter(quantity, choices=choices)
        sec = self.mapping(value, path, ("low", "high"), ("log",))
        low = self.checked(self.real(sec["low"], f"{path}.low"), f"{path}.low", quantity, "low")
        high = self.real(sec["high"], f"{path}.high")
        if not high > low:
            self.fail(f"{path}.high", f"high = {high:g} must be above low = {low:g}")
        if quantity.kind == "h" and high > horizon:
            self.fail(f"{path}.high", f"the step h = {high:g} is larger than t_end = {horizon:g}")
        log = self.flag(sec["log"], f"{path}.log") if "log" in sec else False
        return SearchParameter(quantity, low=low, high=high, log=log)

    def objective(self, value: Any) -> Objective:
        sec = self.mapping(value, "objective", (), _OBJECTIVE_OPTIONAL)
        default = Objective()

        def weight(key: str, fallback: float) -> float:
            if key not in sec:
                return fallback
            w = self.real(sec[key], f"objective.{key}")
            if w < 0:
                self.fail(f"objective.{key}", f"a weight must be >= 0, got {w:g}")
            return w

        return Objective(
            tracking=weight("tracking", default.tracking), tv_u=weight("tv_u", default.tv_u),
            sup_u=weight("sup_u", default.sup_u),
            divergence=weight("divergence", default.divergence),
            aggregate=self.option(sec, "aggregate", "objective.aggregate", AGGREGATES))


def _describe(value: Any) -> str:
    if isinstance(value, dict):
        return "a mapping without `grid` or `distribution`"
    if isinstance(value, list):
        return "a list"
    return f"'{value.text}'"


def _linspace(low: float, high: float, num: int) -> tuple[float, ...]:
    """num values from low to high, equally spaced; the end points exactly; 12 significant digits."""
    if num == 1:
        return (low,)
    return tuple(float(f"{v:.12g}") for v in
                 [low + (high - low) * k / (num - 1) for k in range(num - 1)] + [high])


def _geomspace(low: float, high: float, num: int) -> tuple[float, ...]:
    if num == 1:
        return (low,)
    ratio = math.log(high / low)
    return tuple(float(f"{v:.12g}") for v in
                 [low * math.exp(ratio * k / (num - 1)) for k in range(num - 1)] + [high])


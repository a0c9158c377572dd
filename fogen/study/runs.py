"""The runs of the study (data), the spec each one simulates, and their execution.

A Run names an example spec and the overrides it applies; run_spec() turns it into a
validated PlantSpec through fogen.frontend.spec.simulation_overrides, the rule the
CLI's `fogen simulate` uses too. simulate_runs() simulates every run on the emitted C
(fogen.simulation.simulate) and writes <out_dir>/runs/<run>.csv; everything after
that reads those files back (fogen.study.tables).

The comparison runs swap only the robust term of the proposed design (sign(z_n) or
arctan(10 z_n) in place of sg(z_n, eps), in u and in the D_hat law): they are
"robust-term variants", not the fuzzy controller of the paper's reference
(docs/method.md#robust-term-variants).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from fogen.core.resources import examples_dir
from fogen.study.thresholds import CHAOS_DELTA

EXAMPLES = examples_dir()
QUICK_T_END = 2.0          # quick mode: every run is cut to this horizon (tests; verdicts not meaningful)
OUTSIDE_THEOREM_1 = "outside Theorem 1"

#: how the loop is closed: "joint" = controller and plant integrated together by one scheme (the
#: continuous-time loop); "sampled" = the shipped <name>_step every h, u held, plant on h/10
MODES = ("joint", "sampled")
#: the fractional integrator of a joint loop: "pece" = the emitted C's fixed-memory PECE; "implicit" =
#: fractional backward Euler solved by Newton (the continuous-time reference, fogen.simulation.implicit);
#: "implicit-trapezoid" = the product trapezoid solved by Newton
SOLVERS = ("pece", "implicit", "implicit-trapezoid")

PROPOSED = "proposed sg(z2, eps)"
VARIANT = {"sign": "robust-term variant sign(z2)", "atan10": "robust-term variant arctan(10 z2)"}


@dataclass(frozen=True)
class Run:
    """One run of the study. None means: as in the example file."""

    id: str                        # file stem of its CSV
    example: str                   # spec file under examples/
    r: str | None = None           # reference r(t) override (spec expression text)
    robust: str | None = None      # robust term override: sg | sign | atan10
    uncontrolled: bool = False     # u = 0
    t_end: float | None = None     # horizon override
    eps_min: float | None = None   # floor on epsilon (outside Theorem 1)
    a: float | None = None         # epsilon = exp(-a t) override (sweep)
    h: float | None = None         # step override (sweep)
    x0_shift: tuple[float, ...] | None = None   # added to x(0) (chaos check)
    group: str = "paper"           # paper | chaos | sweep | remedy | refine
    label: str = ""
    mode: str = "joint"            # one of MODES
    solver: str = "pece"           # one of SOLVERS
    spec: tuple = ()               # further spec overrides ((key, value), ...): the deployable modifications
    variant: str = ""              # deployable variant name (deployable table)
    noise: float | None = None     # simulation.noise.std on every state (seed NOISE_SEED), sampled mode
    u_max_of: str = ""             # actuator.u_max = U_MAX_FRACTION sup |u| of this run's CSV (resolve_actuator)
    saturation: str = ""           # design.saturation with that u_max: clip | auxiliary
    u_max: float | None = None     # the resolved actuator.u_max (resolve_actuator fills it in)
    full_only: bool = False        # left out of --quick (the 1e4 s runs)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"run {self.id}: mode {self.mode!r} is not one of {', '.join(MODES)}")
        if self.solver not in SOLVERS:
            raise ValueError(f"run {self.id}: solver {self.solver!r} is not one of {', '.join(SOLVERS)}")
        if self.solver != "pece" and self.mode != "joint":
            raise ValueError(f"run {self.id}: solver {self.solver!r} integrates the joint loop (mode 'joint')")

    @property
    def outside_theorem(self) -> bool:
        return bool(self.eps_min)


EX1 = "paper_second_order.yaml"
EX1_TRACK = "paper_second_order_tracking.yaml"
CHUA = "chua_hartley.yaml"
CHUA_T_UNCONTROLLED = 100.0      # our choice (the paper's figure label fig:nx1x2x3nou100_d suggests 100 s)

SWEEP_A = (0.1, 0.5, 1.0, 2.0)
SWEEP_H = (0.01, 0.005)
EPS_MIN_MORE = (1e-2, 5e-2)     # further eps_min floors of the remedy study (1e-3 is the main one)
REFINE_H = (2e-3, 1e-3)         # smaller steps for the proposed design (h = 0.01 is the example's)


def _num(v: float) -> str:
    return f"{v:g}".replace(".", "p").replace("-", "m")


RUNS: tuple[Run, ...] = (
    Run("ex1_uncontrolled", EX1, uncontrolled=True, label="Example 1, no control (u = 0)"),
    Run("ex1_stab", EX1, label="Example 1, stabilisation r = 0, proposed sg(z2, eps)"),
    Run("ex1_track_sg", EX1_TRACK, robust="sg", label="Example 1, tracking r = sin(0.5 t), proposed sg(z2, eps)"),
    Run("ex1_track_sign", EX1_TRACK, robust="sign",
        label="Example 1, tracking r = sin(0.5 t), robust-term variant sign(z2)"),
    Run("ex1_track_atan10", EX1_TRACK, robust="atan10",
        label="Example 1, tracking r = sin(0.5 t), robust-term variant arctan(10 z2)"),
    Run("chua_uncontrolled", CHUA, uncontrolled=True, t_end=CHUA_T_UNCONTROLLED,
        label="Chua-Hartley, no control (u = 0)"),
    Run("chua_uncontrolled_perturbed", CHUA, uncontrolled=True, t_end=CHUA_T_UNCONTROLLED,
        x0_shift=(CHAOS_DELTA, 0.0, 0.0), group="chaos",
        label=f"Chua-Hartley, no control, x1(0) + {CHAOS_DELTA:g} (chaos check)"),
    Run("chua_controlled", CHUA, label="Chua-Hartley, proposed control"),
    *(Run(f"sweep_sg_a{_num(a)}_h{_num(h)}", EX1_TRACK, robust="sg", a=a, h=h, group="sweep",
          label=f"sweep: tracking, proposed sg(z2, eps), a = {a:g}, h = {h:g}")
      for h in SWEEP_H for a in SWEEP_A),
    *(Run(f"sweep_sign_h{_num(h)}", EX1_TRACK, robust="sign", h=h, group="sweep",
          label=f"sweep: tracking, robust-term variant sign(z2), h = {h:g}")
      for h in SWEEP_H),
    Run("ex1_track_sg_epsmin", EX1_TRACK, robust="sg", eps_min=1e-3, group="remedy",
        label=f"Example 1, tracking, sg with eps = max(exp(-a t), 1e-3) ({OUTSIDE_THEOREM_1})"),
    *(Run(f"ex1_track_sg_epsmin_{_num(e)}", EX1_TRACK, robust="sg", eps_min=e, group="remedy",
          label=f"Example 1, tracking, sg with eps = max(exp(-a t), {e:g}) ({OUTSIDE_THEOREM_1})")
      for e in EPS_MIN_MORE),
    # the same design at smaller steps: does the chattering of sg move with h (a discretisation effect)?
    *(Run(f"refine_sg_h{_num(h)}", EX1_TRACK, robust="sg", h=h, group="refine",
          label=f"Example 1, tracking, proposed sg(z2, eps), h = {h:g} (step refinement)")
      for h in REFINE_H),
)


EX1_SAMPLED = "paper_second_order_sampled.yaml"
SAMPLED_H = (0.01, 0.001)       # the paper's design run the way it ships, at these sampling periods
SAMPLED_T_CAP = 400.0           # horizon cap of those runs (they diverge before it at h = 0.01)
PRESET_LAYER = "preset layer"   # spec value: the eps_inf that `preset: sampled` (D_max = 20) gives at the run's h
CHUA_SAMPLED_D_MAX = 10         # our choice for the Chua-Hartley sampled preset: above its |d| <= 3.5
CHUA_SAMPLED = (("design.preset", "sampled"), ("design.D_max", CHUA_SAMPLED_D_MAX))
LEAKAGE = {"sigma_theta": 1e-3, "sigma_rho": 1e-3, "sigma_D": 1e-3}

#: the deployable variants of Example 1 tracking: name -> (example, spec overrides)
VARIANTS = {
    "paper": (EX1_TRACK, ()),
    "layer": (EX1_TRACK, (("design.boundary_layer", PRESET_LAYER),)),
    "layer + cap": (EX1_SAMPLED, ()),
    "layer + sigma-leakage": (EX1_TRACK, (("design.boundary_layer", PRESET_LAYER), ("design.leakage", LEAKAGE))),
    "layer + dead zone": (EX1_TRACK, (("design.boundary_layer", PRESET_LAYER), ("design.dead_zone", True))),
}
DEPLOYABLE_H = (0.01, 0.001)
DEPLOYABLE_SHORT = 40.0         # in `fogen paper`
DEPLOYABLE_LONG = 600.0         # in `fogen paper --deployable`
GOAL_LONG = 1e4                 # the long horizon (fogen paper --deployable)


def _variant_id(name: str) -> str:
    return name.replace(" + ", "_").replace(" ", "_").replace("-", "_")


def deployable_runs(t_end: float) -> tuple[Run, ...]:
    return tuple(Run(f"dep_{_variant_id(v)}_h{_num(h)}_{mode}_T{_num(t_end)}", ex, robust="sg" if v == "paper" else None,
                     h=h, t_end=t_end, mode=mode, spec=extra, variant=v, group="deployable",
                     label=f"Example 1 tracking, {v}, h = {h:g}, {mode}, {t_end:g} s")
                 for v, (ex, extra) in VARIANTS.items() for h in DEPLOYABLE_H for mode in ("joint", "sampled"))


CONTINUOUS_RUNS: tuple[Run, ...] = (
    Run("ex1_stab_implicit", EX1, solver="implicit", group="continuous",
        label="Example 1, stabilisation, proposed sg(z2, eps), continuous time (implicit reference)"),
    Run("ex1_track_sg_implicit", EX1_TRACK, robust="sg", solver="implicit", group="continuous",
        label="Example 1, tracking, proposed sg(z2, eps), continuous time (implicit reference)"),
    Run("ex1_track_sg_implicit_trapezoid", EX1_TRACK, robust="sg", solver="implicit-trapezoid", group="continuous",
        label="Example 1, tracking, proposed sg(z2, eps), implicit product trapezoid (not L-stable)"),
    Run("chua_controlled_100", CHUA, t_end=100.0, group="continuous",
        label="Chua-Hartley, proposed control, 100 s (PECE)"),
    Run("chua_controlled_implicit", CHUA, t_end=100.0, solver="implicit", group="continuous",
        label="Chua-Hartley, proposed control, 100 s, continuous time (implicit reference)"),
)
SAMPLED_RUNS: tuple[Run, ...] = tuple(
    Run(f"sampled_paper_h{_num(h)}", EX1_TRACK, robust="sg", h=h, t_end=SAMPLED_T_CAP, mode="sampled", group="sampled",
        label=f"Example 1, tracking, the paper's design sampled at h = {h:g} (u held), capped at {SAMPLED_T_CAP:g} s")
    for h in SAMPLED_H)
GOAL_SHORT_RUNS: tuple[Run, ...] = (
    Run("goal_chua_sampled_h0p01_T40", CHUA, h=0.01, t_end=40.0, mode="sampled", spec=CHUA_SAMPLED, group="goal",
        label=f"Chua-Hartley, preset sampled (D_max = {CHUA_SAMPLED_D_MAX}), h = 0.01, sampled, 40 s"),
    Run("goal_chua_sampled_h0p001_T40", CHUA, h=0.001, t_end=40.0, mode="sampled", spec=CHUA_SAMPLED, group="goal",
        label=f"Chua-Hartley, preset sampled (D_max = {CHUA_SAMPLED_D_MAX}), h = 0.001, sampled, 40 s"),
)
GOAL_LONG_RUNS: tuple[Run, ...] = (
    Run("goal_ex1_sampled_h0p01_T1e4", EX1_SAMPLED, h=0.01, t_end=GOAL_LONG, mode="sampled", group="goal",
        label="Example 1 tracking, preset sampled, h = 0.01, sampled, 1e4 s"),
    Run("goal_chua_sampled_h0p01_T1e4", CHUA, h=0.01, t_end=GOAL_LONG, mode="sampled", spec=CHUA_SAMPLED,
        group="goal", label=f"Chua-Hartley, preset sampled (D_max = {CHUA_SAMPLED_D_MAX}), h = 0.01, sampled, 1e4 s"),
)
RUNS = RUNS + CONTINUOUS_RUNS + SAMPLED_RUNS + deployable_runs(DEPLOYABLE_SHORT) + GOAL_SHORT_RUNS
#: `fogen paper --deployable`: the long cells of the deployable table and the 1e4 s goal runs
DEPLOYABLE_RUNS: tuple[Run, ...] = deployable_runs(DEPLOYABLE_LONG) + GOAL_LONG_RUNS


def run_by_id(run_id: str, runs: Sequence[Run] = RUNS) -> Run:
    for run in runs:
        if run.id == run_id:
            return run
    raise KeyError(run_id)


def _rational(v: float):
    import sympy as sp

    return sp.Rational(repr(float(v)))


def run_spec(run: Run, examples: Path = EXAMPLES):
    """The example's PlantSpec with the run's overrides, validated again
    (fogen.frontend.spec.simulation_overrides: the CLI's rule)."""
    from fogen.frontend.spec import load_spec, simulation_overrides

    spec = load_spec(examples / run.example)
    extra = {}
    if run.eps_min is not None:
        extra["design.eps_min"] = _rational(run.eps_min)
    if run.a is not None:
        extra["design.a"] = _rational(run.a)
    if run.r is not None:
        extra["simulation.r"] = run.r
    if run.x0_shift is not None:
        extra["simulation.x0"] = [x + _rational(s) for x, s in zip(spec.simulation.x0, run.x0_shift, strict=True)]
    if run.noise:
        extra["simulation.noise.std"] = _rational(run.noise)
        extra["simulation.noise.seed"] = NOISE_SEED
    if run.u_max_of:
        if run.u_max is None:
            raise ValueError(f"run {run.id}: its actuator.u_max comes from run {run.u_max_of}'s CSV: "
                             "resolve_actuator() first")
        extra["actuator.u_max"] = _rational(run.u_max)
        extra["design.saturation"] = run.saturation
    for key, value in run.spec:
        if value == PRESET_LAYER:
            value = preset_layer(run.h)
        extra[key] = _rational(value) if isinstance(value, float) else value
    return simulation_overrides(spec, t_end=None if run.t_end is None else _rational(run.t_end),
                                h=None if run.h is None else _rational(run.h), robust=run.robust, extra=extra)


NOISE_SEED = 0                  # simulation.noise.seed of every noisy run
U_MAX_FRACTION = 0.5            # actuator.u_max of the saturated runs: this fraction of the unsaturated peak |u|


def resolve_actuator(run: Run, csv_dir: Path, tables: dict | None = None) -> Run:
    """The run with its actuator.u_max: U_MAX_FRACTION times sup |u| of run.u_max_of's CSV in
    csv_dir, to 4 significant digits (the same value whenever it is read again from that file).
    tables: run id -> Table already loaded from csv_dir (the reference's is then not read again)."""
    if not run.u_max_of:
        return run
    from dataclasses import replace

    from fogen.study.tables import Table

    if tables is not None and run.u_max_of in tables:
        reference = tables[run.u_max_of]
    else:
        path = Path(csv_dir) / f"{run.u_max_of}.csv"
        if not path.exists():
            raise FileNotFoundError(f"run {run.id}: actuator.u_max comes from {path}, which does not exist")
        reference = Table.load(path)
    peak = float(max(abs(reference.col("u"))))
    return replace(run, u_max=float(f"{U_MAX_FRACTION * peak:.4g}"))


def preset_layer(h: float | None):
    """eps_inf of `preset: sampled` with D_max = 20 (examples/paper_second_order_sampled.yaml)
    at sampling period h (the example's if None): the layer of the 'layer' variants."""
    from fogen.design.model import build_model

    return build_model(run_spec(Run("layer", EX1_SAMPLED, h=h))).eps_min      # the rule's eps_inf


def horizon(run: Run, spec, quick: bool) -> float:
    t_end = float(spec.simulation.t_end)
    return min(t_end, QUICK_T_END) if quick else t_end


def prepare(run: Run):
    """(spec with overrides, derived controller)."""
    from fogen.codegen.pipeline import Build

    spec = run_spec(run)
    return spec, Build(spec).derivation


@dataclass
class RunOutcome:
    run: Run
    csv: Path | None
    planned_t_end: float | None = None
    stopped: str | None = None
    wall_time: float = 0.0
    notes: list[str] = field(default_factory=list)
    error: str | None = None


def simulate_runs(out_dir: Path, runs: Sequence[Run], quick: bool = False,
                  progress: bool = True) -> dict[str, RunOutcome]:
    """Simulate every run (fogen.simulation.simulate.simulate: its mode and solver; sampled
    runs log the sample nodes only) into out_dir/runs/<run>.csv; one controller build per
    distinct spec. quick cuts every horizon to QUICK_T_END. A run that fails is
    recorded in its RunOutcome (error) and the others go on."""
    from fogen.codegen.pipeline import Build
    from fogen.simulation.simulate import simulate, write_csv

    outcomes: dict[str, RunOutcome] = {}
    builds: dict = {}
    for k, run in enumerate(runs, start=1):
        print(f"fogen paper: [{k}/{len(runs)}] {run.id}: {run.label} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            run = resolve_actuator(run, Path(out_dir) / "runs")
            spec = run_spec(run)
            if spec not in builds:
                builds[spec] = Build(spec)
            t_end = horizon(run, spec, quick)
            res = simulate(builds[spec], t_end=t_end, uncontrolled=run.uncontrolled, progress=progress,
                           mode=run.mode, solver=run.solver, samples_only=run.mode == "sampled")
            path = write_csv(res, Path(out_dir) / "runs" / f"{run.id}.csv")
            outcomes[run.id] = RunOutcome(run, path, t_end, res.stopped, time.perf_counter() - t0,
                                          [n for n in [res.dr_method, *res.notes] if n])
            print(f"fogen paper:     {res.summary()}", file=sys.stderr, flush=True)
        except Exception as exc:          # one failed run must not lose the others; reported below
            outcomes[run.id] = RunOutcome(run, None, error=f"{type(exc).__name__}: {exc}")
            print(f"fogen paper:     FAILED: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
    return outcomes

"""The spec's types and limits: the dataclasses stage 1 hands on (PlantSpec and its
sections), the keys and values the reader accepts, and the limits of what fogen can
build (integrator_design_problem). Read by fogen.frontend.reader and its section modules
(reader_*); re-exported by fogen.frontend.spec, the stage's entry point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from fogen.fractional.fixed_memory import DEFAULT_MARGIN, DEFAULT_WINDOW
from fogen.fractional.kernel import braess_estimate
from fogen.frontend.yaml_tree import shorten


ROBUST_TERMS = ("sg", "sign", "atan10")
CHAIN_RULES = ("paper", "extended")     # terms of zeta_i; see DesignSpec.chain_rule
PRECISIONS = ("double", "float")
PRESETS = ("paper", "sampled")          # design.preset (docs/method.md#deployable-modifications)
LEAKAGE_KINDS = ("sigma", "e")          # design.leakage.kind: sigma- or e-modification
LAYER_RULES = ("auto", "adaptive")      # design.boundary_layer values that derive eps_inf from h
SATURATION_KINDS = ("clip", "auxiliary")  # design.saturation with actuator.u_max (docs/method.md#actuator-limits)


@dataclass(frozen=True)
class LeakageSpec:
    """Leakage of the adaptive laws (docs/method.md#leakage): each law gets
    -sigma w est, w = 1 (sigma-modification) or |z_i| of the law's own error (e-modification)."""

    sigma_theta: sp.Rational = sp.Integer(0)   # theta_hat_{v,i} laws
    sigma_rho: sp.Rational = sp.Integer(0)     # rho_hat_{i-1} laws
    sigma_D: sp.Rational = sp.Integer(0)       # D_hat law
    kind: str = "sigma"                        # sigma | e

    @property
    def active(self) -> bool:
        return any(s > 0 for s in (self.sigma_theta, self.sigma_rho, self.sigma_D))


@dataclass(frozen=True)
class DesignSpec:
    c: tuple[sp.Rational, ...]                 # c_1..c_n > 0
    Gamma: tuple[sp.ImmutableMatrix, ...]      # Gamma_i, q_i x q_i, symmetric PD
    lam: tuple[sp.Rational, ...]               # lambda_1..lambda_{n-1} > 0 (YAML key `lambda`)
    eta: sp.Rational                           # > 0
    a: sp.Rational                             # epsilon(t) = exp(-a t), a > 0
    eps_min: sp.Rational = sp.Integer(0)       # floor on epsilon (docs/method.md#epsilon-floor; outside Theorem 1 if > 0)
    robust: str = "sg"                         # robust-term variant: sg | sign | atan10
    # zeta_i: "paper" = eq:eqzder_vars to the letter; "extended" also subtracts the known
    # chain-rule terms (d alpha/d rho_hat) D^a rho_hat and (d alpha/d r) D^a r (docs/method.md#terms-left-to-rho)
    chain_rule: str = "paper"
    # deployable modifications (docs/method.md#deployable-modifications); the defaults are the paper's design
    preset: str = "paper"                      # paper | sampled
    boundary_layer: str | None = None          # None, "fixed" (a number; eps_min holds it), "auto" or "adaptive"
                                               # (eps_min 0 here: the model's is the rule's, adaptive: eps >= eps_min
                                               # D_bar/D_max; fogen.design.modifications.boundary_layer)
    D_max: sp.Rational | None = None           # projection of D_hat to [0, D_max] (docs/method.md#d-max-projection)
    leakage: LeakageSpec = LeakageSpec()       # docs/method.md#leakage
    dead_zone: bool | str = False              # z_n-driven laws use z_Delta (docs/method.md#dead-zone); "auto":
                                               # its width from the noise (fogen.design.modifications.dead_zone)
    # the gains as run-time inputs of the emitted C (a <name>_gains struct; docs/method.md#runtime-gains);
    # the values above are their defaults
    runtime_gains: bool = False
    # actuator limits (docs/method.md#actuator-limits): None without actuator.u_max; "clip" saturates u,
    # "auxiliary" adds the anti-windup auxiliary system chi with gain aux_gain (default c_n)
    saturation: str | None = None
    aux_gain: sp.Rational | None = None


@dataclass(frozen=True)
class ActuatorSpec:
    """The actuator (YAML key `actuator`; docs/method.md#actuator-limits)."""

    u_max: sp.Rational                          # |u| <= u_max
    rate_max: sp.Rational | None = None         # |du/dt| <= rate_max (simulation: per sample)


@dataclass(frozen=True)
class InitialEstimates:
    theta_v: tuple[tuple[sp.Rational, ...], ...]   # theta_hat_{v,i}(0), q_i values each
    rho: tuple[sp.Rational, ...]                   # rho_hat_i(0), n-1 values
    D: sp.Rational                                  # D_hat(0)


@dataclass(frozen=True)
class NoiseSpec:
    """The sensor of a simulation (YAML key `simulation.noise`; docs/method.md#measurement-noise):
    white Gaussian noise of std[i] on the measured x_i at every sample, then an optional
    quantiser of step `quantum`. What the controller's step sees, never the plant."""

    std: tuple[sp.Rational, ...]                # one per state, >= 0
    seed: int = 0                               # of the noise generator (same seed: same noise)
    quantum: sp.Rational | None = None          # quantiser step > 0; None: no quantiser

    @property
    def active(self) -> bool:
        return any(s > 0 for s in self.std) or self.quantum is not None


@dataclass(frozen=True)
class SimulationSpec:
    theta: tuple[tuple[sp.Rational, ...], ...]  # true theta_i, p_i values each
    d: sp.Expr                                  # disturbance d(t): may use t and U
    r: sp.Expr                                  # reference r(t): may use t and U
    x0: tuple[sp.Rational, ...]                 # n values
    t_end: sp.Rational
    h: sp.Rational
    initial_estimates: InitialEstimates         # defaults to zeros
    noise: NoiseSpec | None = None              # measurement noise and quantiser; None: a perfect sensor


@dataclass(frozen=True)
class IntegratorSpec:
    """The fixed-memory fractional integrator's design (YAML key `integrator`)."""

    h: sp.Rational                              # sampling period [s]; default simulation.h
    horizon: sp.Rational                        # tables valid (kernel error <= tol) up to here [s]; default 10^6 h
    tol: sp.Rational                            # relative kernel tolerance; default 1e-9


Interval = tuple[sp.Rational, sp.Rational]


@dataclass(frozen=True)
class RegionSpec:
    """The operating region (YAML key `region`; docs/method.md#operating-region): the box of
    states, references and estimates the design is checked for and promises. Each entry is
    [lo, hi] with lo < hi; `declared` names the parts the spec gave (the rest are defaults)."""

    x: tuple[Interval, ...]                     # one per state x_1..x_n
    r: Interval                                 # the reference r (x_1 tracks it)
    theta_v: Interval                           # every entry of theta_hat_{v,i}
    rho: Interval                               # every rho_hat_i
    D: Interval                                 # D_hat
    declared: tuple[str, ...] = ()              # of "x", "r", "estimates.theta_v", "estimates.rho", "estimates.D"
    guard: bool = False                         # region.guard: <name>_step reports OUT_OF_REGION (docs/method.md#region-guard)


@dataclass(frozen=True)
class PlantSpec:
    name: str                                   # C identifier; prefix of every emitted symbol
    alpha: sp.Rational                          # Caputo order, 0 < alpha <= 1
    phi: tuple[tuple[sp.Expr, ...], ...]        # phi_i(x_1..x_i), p_i >= 1 entries each; n = len(phi)
    g: sp.Expr                                  # input gain g(x), not identically zero
    design: DesignSpec
    precision: str = "double"                   # double | float
    simulation: SimulationSpec | None = None
    integrator: IntegratorSpec | None = None    # None: no sampling period given (no step function emitted)
    region: RegionSpec | None = None            # the operating region (defaults filled in by the reader)
    actuator: ActuatorSpec | None = None        # actuator limits; None: an actuator that delivers any u
    source: str = "<string>"                    # file name for messages
    spec_hash: str = ""                         # sha256 of the canonical spec content
    warnings: tuple[str, ...] = field(default=())  # non-fatal findings, one line each
    lines: dict = field(default_factory=dict, compare=False, hash=False)  # "design.c" -> YAML line
    tree: Any = field(default=None, compare=False, hash=False, repr=False)  # the validated plain tree
    overridden: dict = field(default_factory=dict, compare=False, hash=False, repr=False)  # path -> origin (with_overrides)

    @property
    def n(self) -> int:
        return len(self.phi)

    @property
    def p(self) -> tuple[int, ...]:
        return tuple(len(f) for f in self.phi)

    @property
    def q(self) -> tuple[int, ...]:
        """q_i = p_1 + ... + p_i, the size of theta_{v,i}."""
        out, s = [], 0
        for pi in self.p:
            s += pi
            out.append(s)
        return tuple(out)


_MAX_SPEC_CHARS = 1_000_000

_TOP_KEYS = ("name", "alpha", "phi", "g", "design")
_TOP_OPTIONAL = ("precision", "simulation", "integrator", "region", "actuator")
_ACTUATOR_KEYS = ("u_max",)
_ACTUATOR_OPTIONAL = ("rate_max",)
_DESIGN_KEYS = ("c", "Gamma", "eta", "a")
_DESIGN_OPTIONAL = ("lambda", "eps_min", "robust", "chain_rule",
                    "preset", "boundary_layer", "D_max", "leakage", "dead_zone", "runtime_gains",
                    "saturation", "aux_gain")
_LEAKAGE_OPTIONAL = ("sigma_theta", "sigma_rho", "sigma_D", "kind")
AUTO_LAYER_DIGITS = 3               # eps_inf of boundary_layer: auto, rounded up to this many digits
_SIM_KEYS = ("theta", "x0", "t_end", "h")
_SIM_OPTIONAL = ("d", "r", "initial_estimates", "noise")
_NOISE_OPTIONAL = ("std", "seed", "quantum")
_INIT_OPTIONAL = ("theta_v", "rho", "D")
_INTEGRATOR_OPTIONAL = ("h", "horizon", "tol")
_REGION_OPTIONAL = ("x", "r", "estimates", "guard")
_REGION_ESTIMATES = ("theta_v", "rho", "D")
# The default operating region (docs/method.md#operating-region): the box verify has always drawn
# its points from. D_hat: [0, D_max] with a projection, else [0, DEFAULT_REGION_D].
DEFAULT_REGION_X = (sp.Rational(-3, 2), sp.Rational(3, 2))
DEFAULT_REGION_R = (sp.Integer(-1), sp.Integer(1))
DEFAULT_REGION_ESTIMATE = (sp.Integer(-2), sp.Integer(2))
DEFAULT_REGION_D = sp.Integer(2)
DEFAULT_HORIZON_STEPS = 10**6       # design horizon of the integrator tables, in steps, by default
DEFAULT_INTEGRATOR_TOL = 1e-9
MAX_SIMULATION_STEPS = 10**6        # t_end / h of one simulation run, and the rows it logs (kept in memory)
DEFAULT_SUBSTEPS = 10               # plant nodes per sample of the sampled closed loop (fogen simulate --substeps)
MAX_PLANT_STEPS = MAX_SIMULATION_STEPS * DEFAULT_SUBSTEPS   # plant nodes of one sampled run

# The integrator designs fogen can build (fogen.fractional: design_soe fits the kernel on
# [K h, margin x horizon] with at most 80 exponential modes). Measured over alpha = 0.001..0.95
# (tol 1e-3..1e-14, horizons up to 4e9 steps): the construction needs at most 10 modes more
# than the Braess-Hackbusch estimate, and no tolerance below ~1e-15 is reached reliably.
TOL_MIN = 1e-13                     # smallest integrator.tol
MAX_HORIZON_STEPS = 4 * 10**9       # integrator.horizon / h: the C node counter saturates at 2^32 - 1
SOE_MODE_ESTIMATE_MAX = 68          # braess_estimate allowed (+ up to 10 measured <= 78 < 80 modes)


def integrator_design_problem(alpha, h, horizon, tol) -> tuple[str, str] | None:
    """(key, one-line message) when the fixed-memory integrator cannot be designed
    for these values, else None. Pure and cheap (no kernel fit): the spec calls
    it before any work, so an infeasible design fails at once instead of running
    the kernel fit to its mode limit (minutes, gigabytes).

    Feasible: TOL_MIN <= tol < 1 and, for alpha < 1, 1 <= N = horizon/h <= MAX_HORIZON_STEPS
    with the Braess-Hackbusch mode estimate ceil(ln(16/tol) ln(8 X) / pi^2) <=
    SOE_MODE_ESTIMATE_MAX, X = max(margin N / K, 2) the fitted range in units of K h."""
    tol_f = float(tol)
    if not TOL_MIN <= tol_f < 1:
        return "integrator.tol", (f"the kernel tolerance must satisfy {TOL_MIN:g} <= tol < 1, got {_num(tol)} "
                                  "(the kernel fit in double precision does not reach tighter relative errors)")
    if alpha == 1:
        return None               # Heun's method: no kernel approximation, no horizon
    steps = float(horizon / h)
    if steps > MAX_HORIZON_STEPS:
        return "integrator.horizon", (f"the design horizon {_num(horizon)} is {steps:.3g} steps of h = {_num(h)}; "
                                      f"at most {MAX_HORIZON_STEPS:.3g} steps (the C node counter saturates at 2^32)")
    ratio = max(DEFAULT_MARGIN * steps / DEFAULT_WINDOW, 2.0)
    if braess_estimate(ratio, tol_f) > SOE_MODE_ESTIMATE_MAX:
        limit = max_horizon_steps(tol_f)
        return "integrator.horizon", (
            f"the design horizon of {steps:.3g} steps (horizon {_num(horizon)} / h {_num(h)}) at tol {tol_f:g} "
            f"needs more than the 80 exponential modes the kernel fit allows: at this tol the horizon "
            f"can be at most {limit:.3g} steps (or loosen integrator.tol)")
    return None


def simulation_size_problem(t_end, h, substeps: int | None, every_node: bool = False) -> str | None:
    """Why a run to t_end at sampling period h is too large, or None; checked before anything
    is allocated. substeps: plant nodes per sample (the sampled loop; None: the joint loop,
    one node per step): the plant nodes t_end / h x substeps are at most MAX_PLANT_STEPS
    (their times and the disturbance are arrays of that length), the rows logged (the
    samples, or with every_node each plant node) at most MAX_SIMULATION_STEPS."""
    samples = math.floor(float(t_end) / float(h) * (1 + 1e-12))
    nodes = samples * (substeps or 1)
    if nodes > MAX_PLANT_STEPS:
        return (f"t_end / h x substeps = {samples} x {substeps} = {float(nodes):.3g} plant steps; a sampled run "
                f"takes at most {float(MAX_PLANT_STEPS):.0e} (they are kept in memory): lower substeps or "
                "shorten t_end")
    rows = nodes if every_node else samples
    if rows > MAX_SIMULATION_STEPS:
        return (f"{float(rows):.3g} rows to log (t_end / h x substeps = {samples} x {substeps}); a run logs at "
                f"most {float(MAX_SIMULATION_STEPS):.0e} rows: log the samples only, lower substeps or shorten "
                "t_end")
    return None


def round_up(value: float, digits: int) -> sp.Rational:
    """The smallest decimal with `digits` significant digits that is >= value (value > 0)."""
    exponent = sp.floor(sp.log(sp.Rational(repr(value)), 10))
    scale = sp.Integer(10) ** (digits - 1 - exponent)
    return sp.ceiling(sp.Rational(repr(value)) * scale) / scale


def max_horizon_steps(tol: float) -> float:
    """The longest design horizon, in steps, integrator_design_problem accepts at `tol`."""
    log_8x = SOE_MODE_ESTIMATE_MAX * math.pi ** 2 / math.log(16.0 / tol)
    by_modes = math.exp(min(log_8x, 700.0)) / 8.0 * DEFAULT_WINDOW / DEFAULT_MARGIN
    return min(by_modes, float(MAX_HORIZON_STEPS))


def _num(value) -> str:
    """An exact number as a message shows it: 1/100 as 0.01, 10^300 as 1e+300."""
    try:
        f = float(value)
    except (TypeError, ValueError, OverflowError):
        return shorten(str(value))
    return f"{f:g}"

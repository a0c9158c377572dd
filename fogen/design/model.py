"""Stage 2: PlantSpec -> PlantModel.

The model fixes the symbols and the memory layout every later stage uses:
the state x, the controller estimate vector, the true-parameter vector of the
plant. Nothing after this stage reads the spec.

Estimate vector layout (docs/method.md#controller-state):

    est = [theta_hat_{v,1} (q_1), theta_hat_{v,2} (q_2), ..., theta_hat_{v,n} (q_n),
           rho_hat_1, ..., rho_hat_{n-1}, D_hat]

theta_hat_{v,i} estimates theta_{v,i} = [theta_i; theta_{i-1}; ...; theta_1]
(eq:eqzder_vars), so its first p_i entries estimate theta_i and its last p_1
entries estimate theta_1. Size: q_1 + ... + q_n + n.

Runtime gains (design.runtime_gains, docs/method.md#runtime-gains): the model then
carries a positive SYMBOL for each of c_i, the entries of Gamma_i (symmetric: entry
(k, j) is the symbol of (j, k)), lambda_i, eta, a and, when the modification is on,
eps_inf, D_max and the leakage rates; `gains` lists them in the layout of the
emitted `<name>_gains` vector with the spec's values as defaults. Nothing else
changes: the derivation builds the same expressions over these symbols.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import sympy as sp

from fogen.core import symbols
from fogen.design.modifications import MODIFICATIONS, model_fields
from fogen.design.vocabulary import Label
from fogen.frontend.schema import (
    DEFAULT_REGION_D,
    DEFAULT_REGION_ESTIMATE,
    DEFAULT_REGION_R,
    DEFAULT_REGION_X,
    NoiseSpec,
    RegionSpec,
)
from fogen.frontend.spec import PlantSpec


@dataclass(frozen=True)
class Slot:
    """One entry of a C array: its C-friendly name and what it means."""

    name: str         # e.g. "theta_v2_1"
    symbol: sp.Symbol
    meaning: str      # e.g. "theta_hat_{v,2}[1]: estimate of theta_2[1]"
    latex: str = ""   # e.g. r"\hat{\theta}_{v,2,1}"


@dataclass(frozen=True)
class Gain:
    """One entry of the runtime gain vector <name>_gains (layout <NAME>_GAIN_*)."""

    name: str         # e.g. "c1", "Gamma2_1_2", "lambda1", "eta", "a", "eps_inf", "D_max", "sigma_theta"
    symbol: sp.Symbol  # the symbol the design uses (Gamma_i below the diagonal: the symbol of its mirror)
    default: sp.Rational
    meaning: str
    rule: str          # positive | gamma (an entry of Gamma_i: Gamma_i symmetric positive definite)
    latex: str = ""
    block: tuple[int, ...] = ()   # gamma: (i, j, k), 1-based: entry (j, k) of Gamma_i


@dataclass(frozen=True)
class SimulationModel:
    """The simulation section resolved into the model's layouts (every later stage
    reads these; none goes back to the spec)."""

    x0: tuple[sp.Rational, ...]                # x(0), n values
    est0: tuple[sp.Rational, ...]              # the estimates at t = 0, in the `estimates` layout
    theta: tuple[sp.Rational, ...]             # true parameters, in the `theta_slots` layout
    r: sp.Expr                                 # reference r(t)
    d: sp.Expr                                 # disturbance d(t)
    t_end: sp.Rational
    h: sp.Rational                             # integration step of a joint simulation
    noise: NoiseSpec | None = None             # the sensor: noise and quantiser on what the step sees


@dataclass(frozen=True)
class OperatingRegion:
    """The spec's operating region in the model's layouts (docs/method.md#operating-region):
    [lo, hi] per state, for r and per entry of the estimate vector."""

    x: tuple[tuple[float, float], ...]         # x_1..x_n
    r: tuple[float, float]
    est: tuple[tuple[float, float], ...]       # in the `estimates` layout
    declared: tuple[str, ...] = ()             # the parts the spec gave ("x", "r", "estimates.D", ...)
    guard: bool = False                        # the emitted step reports OUT_OF_REGION outside x and r


@dataclass(frozen=True)
class PlantModel:
    name: str
    n: int
    p: tuple[int, ...]
    q: tuple[int, ...]
    alpha: sp.Rational
    x: tuple[sp.Symbol, ...]
    phi: tuple[sp.ImmutableMatrix, ...]        # phi_i as column vectors (p_i x 1)
    g: sp.Expr
    # controller inputs besides x
    t: sp.Symbol
    r: sp.Symbol
    dr: sp.Symbol                              # D^alpha r
    theta_hat_v: tuple[sp.ImmutableMatrix, ...]  # q_i x 1 symbol vectors
    rho_hat: tuple[sp.Symbol, ...]             # n-1
    D_hat: sp.Symbol
    estimates: tuple[Slot, ...]                # the est vector, in order
    # plant-only inputs (simulation and checks)
    theta: tuple[sp.ImmutableMatrix, ...]      # true theta_i, p_i x 1 symbols
    theta_slots: tuple[Slot, ...]              # the theta vector: theta_1, ..., theta_n
    d: sp.Symbol                               # disturbance value d(t)
    u: sp.Symbol                               # control input (plant argument)
    # design
    c: tuple[sp.Rational, ...]
    Gamma: tuple[sp.ImmutableMatrix, ...]
    lam: tuple[sp.Rational, ...]
    eta: sp.Rational
    a: sp.Rational
    robust: str
    chain_rule: str                            # "paper" | "extended" (terms of zeta_i)
    precision: str
    spec_hash: str
    # fixed-memory integrator (docs/method.md#controller-state)
    h: float | None                            # sampling period [s]; None: no integrator, no step
    horizon: float | None                      # design horizon of its tables [s]
    tol: float | None                          # relative kernel tolerance
    simulation: SimulationModel | None = None  # the spec's simulation section, in model layouts
    # deployable modifications (docs/method.md#deployable-modifications); defaults: the paper's design
    preset: str = "paper"
    eps_min: sp.Rational = sp.Integer(0)       # the floor of eps: eps_inf of a boundary layer, or design.eps_min
    boundary_layer: str | None = None          # None | "fixed" | "auto" | "adaptive"; the floor itself is eps_min
    D_max: sp.Rational | None = None           # D_hat projected to [0, D_max], the clamped value in u
    sigma_theta: sp.Rational = sp.Integer(0)   # leakage rates of the theta_hat, rho_hat, D_hat laws
    sigma_rho: sp.Rational = sp.Integer(0)
    sigma_D: sp.Rational = sp.Integer(0)
    leakage_kind: str = "sigma"                # sigma: w = 1; e: w = |z_i| (the law's own error)
    dead_zone: bool = False                    # z_n-driven laws use z_Delta = z_n - sat_w(z_n), w = eps or:
    dead_zone_width: sp.Rational | None = None  # the zone's fixed half-width w (dead_zone: auto, from the noise)
    # runtime gains (docs/method.md#runtime-gains): () for a constant-gain build
    gains: tuple[Gain, ...] = ()
    region: OperatingRegion | None = None      # what the design is checked for (build_model always sets it)
    # actuator limits (docs/method.md#actuator-limits): u = sat(v) = min(max(v, -u_max), u_max) for
    # saturation "clip" and "auxiliary"; "auxiliary" adds the estimate slot chi (last) with
    # D^a chi = -aux_gain chi + g (sat(v) - v)
    u_max: sp.Rational | None = None
    rate_max: sp.Rational | None = None        # simulation only: the plant input moves at most rate_max h per sample
    saturation: str | None = None
    aux_gain: sp.Rational | None = None
    chi: sp.Symbol | None = None               # the auxiliary state (saturation "auxiliary")

    @property
    def modified(self) -> bool:
        """True when any deployable modification is on (the design is not the paper's)."""
        return any(mod.active(self) for mod in MODIFICATIONS)

    @property
    def runtime_gains(self) -> bool:
        return bool(self.gains)

    @property
    def gain_defaults(self) -> dict[sp.Symbol, sp.Rational]:
        """symbol -> default value of every runtime gain (empty for a constant-gain build)."""
        return {g.symbol: g.default for g in self.gains}

    def numeric(self, value):
        """A design value (a number, or an expression of runtime gains) at the default gains."""
        return sp.sympify(value).xreplace(self.gain_defaults) if self.gains else value

    def constant(self) -> PlantModel:
        """The same model with every runtime gain replaced by its default: the constant-gain
        design the runtime one equals at the defaults."""
        if not self.gains:
            return self

        def at_defaults(value):
            if value is None:
                return None
            if isinstance(value, sp.MatrixBase):
                return sp.ImmutableMatrix(self.numeric(value))
            if isinstance(value, tuple):
                return tuple(at_defaults(v) for v in value)
            return self.numeric(value)

        return dataclasses.replace(self, gains=(), **{f: at_defaults(getattr(self, f)) for f in GAIN_FIELDS})

    @property
    def n_est(self) -> int:
        return len(self.estimates)

    @property
    def n_theta(self) -> int:
        return len(self.theta_slots)

    @property
    def base_labels(self) -> dict[sp.Symbol, Label]:
        """What each input symbol of the design is (for printing)."""
        out = {self.t: Label("t", "t"), self.r: Label("r", "r"), self.dr: Label("dr", r"D^{\alpha} r"),
               self.d: Label("d", "d"), self.u: Label("u", "u")}
        out.update({x: Label(x.name, f"x_{{{i}}}", index=(i,)) for i, x in enumerate(self.x, start=1)})
        out.update({s.symbol: Label(s.name, s.latex) for s in (*self.estimates, *self.theta_slots)})
        out.update({g.symbol: Label(g.name, g.latex, "gain") for g in self.gains if not g.block or g.block[1] <= g.block[2]})
        return out

    def theta_v(self, i: int) -> sp.ImmutableMatrix:
        """theta_{v,i} = [theta_i; ...; theta_1] (1-based i), true values."""
        return sp.ImmutableMatrix.vstack(*[self.theta[j - 1] for j in range(i, 0, -1)])


def _vec(prefix: str, size: int) -> sp.ImmutableMatrix:
    return sp.ImmutableMatrix([sp.Symbol(f"{prefix}_{k}", real=True) for k in range(1, size + 1)])


def build_model(spec: PlantSpec) -> PlantModel:
    n, p, q = spec.n, spec.p, spec.q
    theta_hat_v = tuple(_vec(f"theta_v{i}", q[i - 1]) for i in range(1, n + 1))
    rho_hat = tuple(sp.Symbol(f"rho{i}", real=True) for i in range(1, n))
    D_hat = sp.Symbol("D", real=True)

    est: list[Slot] = []
    for i in range(1, n + 1):
        # entry k of theta_hat_{v,i} estimates component m of theta_j, walking j = i, i-1, ..., 1
        owners = [(j, m) for j in range(i, 0, -1) for m in range(1, p[j - 1] + 1)]
        for k, (j, m) in enumerate(owners, start=1):
            sym = theta_hat_v[i - 1][k - 1]
            est.append(Slot(sym.name, sym, f"theta_hat_{{v,{i}}}[{k}]: step-{i} estimate of theta_{j}[{m}]",
                            rf"\hat{{\theta}}_{{v,{i},{k}}}"))
    for i, sym in enumerate(rho_hat, start=1):
        est.append(Slot(sym.name, sym, f"rho_hat_{i}: estimate of the bound of the approximation error rho_{i}",
                        rf"\hat{{\rho}}_{{{i}}}"))
    est.append(Slot(D_hat.name, D_hat, "D_hat: estimate of the disturbance bound D", r"\hat{D}"))
    design = spec.design
    modified = model_fields(spec)          # the modifications' rules (fogen.design.modifications)
    chi = modified["chi"]
    if chi is not None:
        est.append(Slot(chi.name, chi, "chi: state of the anti-windup auxiliary system (docs/method.md#actuator-limits)",
                        r"\chi"))

    theta = tuple(_vec(f"theta{i}", p[i - 1]) for i in range(1, n + 1))
    theta_slots = tuple(
        Slot(s.name, s, f"theta_{i}[{k}]: true parameter", rf"\theta_{{{i},{k}}}")
        for i in range(1, n + 1) for k, s in enumerate(theta[i - 1], start=1)
    )
    model = PlantModel(
        name=spec.name, n=n, p=p, q=q, alpha=spec.alpha,
        x=symbols.states(n),
        phi=tuple(sp.ImmutableMatrix(list(f)) for f in spec.phi),
        g=spec.g,
        t=symbols.TIME, r=sp.Symbol("r", real=True), dr=sp.Symbol("dr", real=True),
        theta_hat_v=theta_hat_v, rho_hat=rho_hat, D_hat=D_hat, estimates=tuple(est),
        theta=theta, theta_slots=theta_slots,
        d=sp.Symbol("d", real=True), u=sp.Symbol("u", real=True),
        c=design.c, Gamma=design.Gamma, lam=design.lam, eta=design.eta, a=design.a,
        robust=design.robust, chain_rule=design.chain_rule,
        precision=spec.precision, spec_hash=spec.spec_hash,
        **_integrator_fields(spec),
        simulation=_simulation(spec),
        preset=design.preset, region=_region(spec, est), **modified,
    )
    return with_runtime_gains(model) if design.runtime_gains else model


def _region(spec: PlantSpec, est: list[Slot]) -> OperatingRegion:
    """The spec's region in model layouts; a PlantSpec made without the reader gets its defaults."""
    reg = spec.region or RegionSpec(x=(DEFAULT_REGION_X,) * spec.n, r=DEFAULT_REGION_R,
                                    theta_v=DEFAULT_REGION_ESTIMATE, rho=DEFAULT_REGION_ESTIMATE,
                                    D=(0, spec.design.D_max if spec.design.D_max is not None else DEFAULT_REGION_D))

    def box(interval):
        return float(interval[0]), float(interval[1])

    n_theta = sum(spec.q)
    per_est = [box(reg.theta_v)] * n_theta + [box(reg.rho)] * (spec.n - 1) + [box(reg.D)]
    if len(est) > len(per_est):          # chi, the auxiliary state (0 while the actuator is not saturated)
        per_est.append(CHI_BOX)
    assert len(per_est) == len(est)
    return OperatingRegion(x=tuple(box(i) for i in reg.x), r=box(reg.r), est=tuple(per_est),
                           declared=reg.declared, guard=reg.guard)


CHI_BOX = (-1.0, 1.0)    # where verify draws the auxiliary state chi (it is not part of the spec's region)

#: The PlantModel fields with_runtime_gains turns into gain symbols (and constant() back).
GAIN_FIELDS = ("c", "Gamma", "lam", "eta", "a") + tuple(f for mod in MODIFICATIONS for f in mod.gain_fields)


def with_runtime_gains(m: PlantModel) -> PlantModel:
    """The model with its gains as symbols (the spec's values as defaults), in the layout of
    <name>_gains: c_1..c_n, Gamma_1..Gamma_n (each q_i x q_i, row-major), lambda_1..lambda_{n-1},
    eta, a, then eps_inf (a boundary layer or eps floor), D_max, sigma_theta, sigma_rho, sigma_D,
    dead_zone (the width of dead_zone: auto) (those in force)."""
    if m.gains:
        return m
    gains: list[Gain] = []

    def gain(name, default, meaning, rule="positive", latex="", block=()):
        # positive: c, lambda, eta, a, eps_inf, D_max, the leakage rates and the diagonal of Gamma_i
        # (set_gains rejects anything else); an off-diagonal entry of Gamma_i is only real
        positive = rule == "positive" or (rule == "gamma" and block[1] == block[2])
        sym = sp.Symbol(name, positive=True) if positive else sp.Symbol(name, real=True)
        gains.append(Gain(name, sym, sp.Rational(default), meaning, rule, latex or name, block))
        return sym

    c = tuple(gain(f"c{i}", v, f"c_{i} > 0", latex=f"c_{{{i}}}") for i, v in enumerate(m.c, start=1))
    Gamma = []
    for i, G in enumerate(m.Gamma, start=1):
        q = G.rows
        upper = {}
        for j in range(q):
            for k in range(q):
                if j <= k:
                    upper[(j, k)] = gain(f"Gamma{i}_{j + 1}_{k + 1}", G[j, k],
                                         f"Gamma_{i}[{j + 1}][{k + 1}] (Gamma_{i} symmetric positive definite)",
                                         "gamma", rf"\Gamma_{{{i},{j + 1}{k + 1}}}", (i, j + 1, k + 1))
                else:
                    gains.append(Gain(f"Gamma{i}_{j + 1}_{k + 1}", upper[(k, j)], sp.Rational(G[j, k]),
                                      f"Gamma_{i}[{j + 1}][{k + 1}] = Gamma_{i}[{k + 1}][{j + 1}] (symmetric)",
                                      "gamma", "", (i, j + 1, k + 1)))
        Gamma.append(sp.ImmutableMatrix(q, q, lambda j, k: upper[(min(j, k), max(j, k))]))
    lam = tuple(gain(f"lambda{i}", v, f"lambda_{i} > 0", latex=rf"\lambda_{{{i}}}") for i, v in enumerate(m.lam, start=1))
    eta = gain("eta", m.eta, "eta > 0", latex=r"\eta")
    a = gain("a", m.a, "a > 0: eps(t) = exp(-a t)")
    fields = dict(c=c, Gamma=tuple(Gamma), lam=lam, eta=eta, a=a)
    for mod in MODIFICATIONS:          # eps_inf, D_max, sigma_theta, sigma_rho, sigma_D, dead_zone: those in force
        fields.update(mod.runtime_gains(m, gain))
    return dataclasses.replace(m, gains=tuple(gains), **fields)


def _simulation(spec: PlantSpec) -> SimulationModel | None:
    sim = spec.simulation
    if sim is None:
        return None
    init = sim.initial_estimates
    return SimulationModel(
        x0=tuple(sim.x0),
        est0=(*(v for vec in init.theta_v for v in vec), *init.rho, init.D,
              *((sp.Integer(0),) if spec.design.saturation == "auxiliary" else ())),
        theta=tuple(v for vec in sim.theta for v in vec),
        r=sim.r, d=sim.d, t_end=sim.t_end, h=sim.h, noise=sim.noise)


def _integrator_fields(spec: PlantSpec) -> dict:
    i = spec.integrator
    if i is None:
        return dict(h=None, horizon=None, tol=None)
    return dict(h=float(i.h), horizon=float(i.horizon), tol=float(i.tol))

"""The variables of an FMU, from the build's manifest (never from the header).

    controller_interface(manifest, sim, fmi, dr_on_target, exporter) -> Interface
    plant_interface(manifest, sim, fmi, exporter) -> Interface

An Interface is everything the templates (templates/fmu/) need to know: the
model identifier, the value references in blocks by role (the C model indexes
its `v[]` by them), causality, variability, start values, the InitialUnknowns'
dependencies, the token, and the one-step convention the modelDescription's
description states (docs/fmu.md#the-one-step-convention).
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

from fogen.codegen.manifest import Manifest
from fogen.core.errors import FogenError, InternalError
from fogen.design.model import SimulationModel

#: What u is after doStep: stated in the controller FMU's description and in docs/fmu.md.
ONE_STEP_CONVENTION = (
    "One-step convention: doStep(t_k, h) reads the inputs set for t_k = t0 + k h, calls {name}_step once, "
    "and afterwards u is u_k, the control the firmware holds on [t_k, t_k + h); so step the controller "
    "before the plant within each communication step (a master that steps both in parallel delays u by "
    "one h). The communication step must be h = {h} s.")
PLANT_CONVENTION = (
    "The plant of spec {name} (fogen): its fixed-memory integrator on h/{substeps}, u held over each "
    "communication step; doStep(t_k, h) integrates [t_k, t_k + h) with the u set for t_k and afterwards "
    "x is x(t_k + h). The node at t_k + h enters the history when the next u is known (its f is the mean "
    "with the old and the new u, as fogen simulate --mode sampled). The communication step must be "
    "h = {h} s.")


@dataclass(frozen=True)
class Variable:
    """One FMI scalar variable."""

    name: str
    vr: int                          # value reference (unique over all types)
    role: str                        # time, x, r, dr, u, status, est, t0, est0, gain | u_in, d_scale, x_out, x0, theta
    causality: str                   # independent | input | output | parameter
    variability: str                 # continuous | discrete | fixed | tunable
    description: str
    start: float | None = None       # None: no start (independent, initial="calculated")
    initial: str | None = None       # exact | calculated | None (independent, input: not given)
    integer: bool = False            # Integer (FMI 2) / Int32 (FMI 3), else Real / Float64
    depends: tuple[int, ...] = ()    # initial unknowns: the value references it is computed from
    slot: int = -1                   # gain: index in <name>_gains.v
    mirror: int = -1                 # gain: the mirror entry of an off-diagonal Gamma_i entry, else -1


@dataclass(frozen=True)
class Block:
    """The value references of one role: first, count (the C model addresses them as ranges)."""

    role: str
    first: int
    count: int


@dataclass(frozen=True)
class Interface:
    kind: str                        # controller | plant
    name: str                        # the spec name (C prefix of the emitted controller)
    identifier: str                  # modelIdentifier: <name> or <name>_plant
    fmi: int                         # 2 | 3
    precision: str
    h: float
    substeps: int
    t_end: float | None
    dr_on_target: bool
    runtime_gains: bool
    token: str                       # FMI 2 guid / FMI 3 instantiationToken
    description: str
    variables: tuple[Variable, ...]
    build_hash: str
    status_names: tuple[tuple[int, str], ...]     # the manifest's status codes (value, name)

    @property
    def blocks(self) -> tuple[Block, ...]:
        out: list[Block] = []
        for v in self.variables:
            if out and out[-1].role == v.role:
                out[-1] = Block(v.role, out[-1].first, out[-1].count + 1)
            else:
                out.append(Block(v.role, v.vr, 1))
        return tuple(out)

    def block(self, role: str) -> Block:
        return next(b for b in self.blocks if b.role == role)

    def has(self, role: str) -> bool:
        return any(v.role == role for v in self.variables)

    @property
    def outputs(self) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.causality == "output")

    @property
    def initial_unknowns(self) -> tuple[Variable, ...]:
        return tuple(v for v in self.outputs if v.initial == "calculated")

    def position(self, v: Variable) -> int:
        """FMI 2's 1-based index of v in ModelVariables."""
        return self.variables.index(v) + 1

    def depends_indices(self, v: Variable) -> str:
        """FMI 2's `dependencies` of an initial unknown: the indices of what it is computed from."""
        return " ".join(str(self.position(self.variables[vr])) for vr in v.depends)

    def depends_references(self, v: Variable) -> str:
        """FMI 3's `dependencies`: the value references."""
        return " ".join(str(vr) for vr in v.depends)


def exporter_fingerprint(texts: list[bytes]) -> str:
    """sha256 of what shapes an FMU besides the build: the exporter's sources and templates."""
    h = hashlib.sha256()
    for t in texts:
        h.update(hashlib.sha256(t).digest())
    return h.hexdigest()


def token(build_hash: str, kind: str, fmi: int, dr_on_target: bool, fingerprint: str) -> str:
    """The GUID / instantiation token: from the build hash, the FMU's kind and options and the
    exporter (same build, same exporter -> same token), in the GUID form {8-4-4-4-12}."""
    digest = hashlib.sha256(f"fogen fmu\n{build_hash}\n{kind}\nfmi{fmi}\ndr on-target {dr_on_target}\n"
                            f"{fingerprint}\n".encode()).hexdigest()
    return "{" + "-".join((digest[:8], digest[8:12], digest[12:16], digest[16:20], digest[20:32])) + "}"


class _Numbering:
    """Value references in order of creation, from 0."""

    def __init__(self):
        self.variables: list[Variable] = []

    def add(self, name: str, role: str, causality: str, variability: str, description: str, **kw) -> Variable:
        v = Variable(name, len(self.variables), role, causality, variability, description, **kw)
        self.variables.append(v)
        return v

    def computed_from(self, outputs: list[Variable], starts: list[Variable]) -> None:
        """outputs[k] is initially starts[k] (an InitialUnknown depending on that parameter)."""
        for out, start in zip(outputs, starts, strict=True):
            self.variables[out.vr] = dataclasses.replace(out, depends=(start.vr,))


def identifier(name: str, kind: str) -> str:
    """The modelIdentifier (and the .fmu's stem) of an FMU of spec `name`: <name>, <name>_plant."""
    return name if kind == "controller" else f"{name}_{kind}"


def _need_step(m: Manifest) -> None:
    if m.h is None or not m.has("step"):
        raise FogenError(f"{m.name}: the spec gives no sampling period (integrator.h or simulation.h): "
                         "an FMU needs the controller step")


def _status_names(m: Manifest) -> tuple[tuple[int, str], ...]:
    return tuple(sorted((code, name) for name, code in m.status.items()))


def controller_interface(m: Manifest, sim: SimulationModel | None, fmi: int, dr_on_target: bool,
                         fingerprint: str) -> Interface:
    """The controller FMU's variables: inputs x[1..n], r (and dr unless D^alpha r is computed on
    target), outputs u, status and the estimates (manifest names), parameters t0, the initial
    estimates est0.<name> and, in a runtime-gain build, the gains (tunable)."""
    _need_step(m)
    n = m.sizes["NX"]
    x0 = [float(v) for v in sim.x0] if sim is not None else [0.0] * n
    est0 = [float(v) for v in sim.est0] if sim is not None else [0.0] * m.sizes["NEST"]
    vs = _Numbering()
    vs.add("time", "time", "independent", "continuous", "simulation time [s]")
    for i, state in enumerate(m.states, start=1):
        vs.add(f"x[{i}]", "x", "input", "continuous", f"measured state {state} at the communication point",
               start=x0[i - 1])
    vs.add("r", "r", "input", "continuous", "reference r(t) at the communication point", start=0.0)
    if not dr_on_target:
        vs.add("dr", "dr", "input", "continuous", "D^alpha r(t), the Caputo derivative of r from t0", start=0.0)
    vs.add("u", "u", "output", "discrete", "control u_k, held on [t_k, t_k + h) (one-step convention)",
           initial="calculated")
    vs.add("status", "status", "output", "discrete",
           "status of the last " + m.name + "_step: " + ", ".join(f"{c} {s}" for c, s in _status_names(m)),
           initial="calculated", integer=True)
    est_outputs = [vs.add(s.name, "est", "output", "discrete", s.meaning, initial="calculated")
                   for s in sorted(m.estimates, key=lambda s: s.index)]
    vs.add("t0", "t0", "parameter", "fixed", "time of sample 0 [s]: the k-th doStep starts at t0 + k h; "
           f"{m.name}_step gets t = k h", start=0.0, initial="exact")
    starts = [vs.add(f"est0.{s.name}", "est0", "parameter", "fixed", f"initial value of {s.name}",
                     start=est0[s.index], initial="exact") for s in sorted(m.estimates, key=lambda s: s.index)]
    vs.computed_from(est_outputs, starts)
    by_block = {g.block: g for g in m.gains if g.block}
    for g in sorted(m.gains, key=lambda g: g.index):
        if g.block and g.block[1] > g.block[2]:
            continue                 # the lower triangle of Gamma_i follows its mirror
        mirror = by_block.get((g.block[0], g.block[2], g.block[1])) if g.block and g.block[1] != g.block[2] else None
        vs.add(g.name, "gain", "parameter", "tunable",
               g.meaning + (f"; sets {mirror.name} too" if mirror else "") + f" (checked by {m.name}_check_gains)",
               start=g.default, initial="exact", slot=g.index, mirror=mirror.index if mirror else -1)
    description = (f"Adaptive backstepping controller {m.name} (fogen {m.fogen_version}, {m.precision}"
                   + (", D^alpha r computed from the samples of r" if dr_on_target else "")
                   + (", runtime gains" if m.gains else "") + "). "
                   + ONE_STEP_CONVENTION.format(name=m.name, h=repr(m.h)))
    return _interface(m, sim, fmi, "controller", vs.variables, description, dr_on_target, fingerprint)


def plant_interface(m: Manifest, sim: SimulationModel | None, fmi: int, fingerprint: str) -> Interface:
    """The plant FMU's variables: inputs u and d_scale (the spec's d(t) times it), outputs
    x[1..n], parameters t0, x0[1..n] and theta (manifest names)."""
    _need_step(m)
    if sim is None:
        raise FogenError(f"{m.name}: the spec has no `simulation` section (theta, x0, d): the plant FMU "
                         "needs it")
    vs = _Numbering()
    vs.add("time", "time", "independent", "continuous", "simulation time [s]")
    vs.add("u", "u_in", "input", "continuous", "control u, held over the communication step", start=0.0)
    vs.add("d_scale", "d_scale", "input", "continuous", "factor on the spec's disturbance d(t)", start=1.0)
    outs = [vs.add(f"x[{i}]", "x_out", "output", "continuous", f"plant state {s}", initial="calculated")
            for i, s in enumerate(m.states, start=1)]
    vs.add("t0", "t0", "parameter", "fixed", "time of the plant's start [s]: the k-th doStep starts at "
           "t0 + k h; d is evaluated at the time since t0", start=0.0, initial="exact")
    starts = [vs.add(f"x0[{i}]", "x0", "parameter", "fixed", f"initial state {s}", start=float(sim.x0[i - 1]),
                     initial="exact") for i, s in enumerate(m.states, start=1)]
    for s in sorted(m.theta, key=lambda s: s.index):
        vs.add(s.name, "theta", "parameter", "fixed", s.meaning, start=float(sim.theta[s.index]), initial="exact")
    vs.computed_from(outs, starts)
    rate = m.design.get("rate_max")
    description = PLANT_CONVENTION.format(name=m.name, substeps=m.substeps, h=repr(m.h)) + (
        f" The actuator's rate limit applies to u: |u_k - u_(k-1)| <= rate_max h, rate_max = {rate!r}."
        if rate is not None else "")
    return _interface(m, sim, fmi, "plant", vs.variables, description, False, fingerprint)


def _interface(m: Manifest, sim, fmi: int, kind: str, variables, description: str, dr_on_target: bool,
               fingerprint: str) -> Interface:
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        raise InternalError(f"{m.name}: two FMU variables of the same name: "
                            f"{sorted({n for n in names if names.count(n) > 1})}")
    return Interface(
        kind=kind, name=m.name, identifier=identifier(m.name, kind), fmi=fmi, precision=m.precision, h=float(m.h),
        substeps=int(m.substeps), t_end=float(sim.t_end) if sim is not None else None,
        dr_on_target=dr_on_target, runtime_gains=bool(m.gains),
        token=token(m.build_hash, kind, fmi, dr_on_target, fingerprint), description=description,
        variables=tuple(variables), build_hash=m.build_hash, status_names=_status_names(m))

"""Stage 5: closed-loop simulation through the emitted C.

Two drivers, both in the emitted C (left out of firmware by <NAME>_NO_SIM):

  sampled  what ships (docs/method.md#closed-loop-simulation): `<name>_step` runs every
           h on a real <name>_ctrl, u is held between samples (zero-order hold), and
           the plant D^alpha x = f(x, u, theta, d) is integrated on the grid h / M
           (M = substeps, a generation-time option) by its own fixed-memory tables
           (`<name>_smp_*`); at a sample node the plant's f enters the history as the
           mean of its values before and after the jump of u (second order, tested);
  joint    plant and controller as one commensurate system D^alpha X = F(t, X),
           X = [x; est], integrated with graded start-up at step h (`<name>_sim_*`):
           the continuous-time controller of the paper.

Python supplies r, D^alpha r and d at the node times the C reports (`sim_times`,
`smp_times`), reads the state back and writes the CSV, its sidecar JSON and the
plots (fogen/simulation/outputs.py). D^alpha r (option dr): "exact", the closed form or the numerical quadrature of
fogen.fractional.caputo at each node; "on-target" (sampled mode), what firmware computes
from the samples of r alone: `<name>_ref_step`, the fixed-memory L1 differentiator
(`<name>_smp_run_ref`; docs/differentiator.md), D^alpha r(0) = 0, the value of the last
sample held between samples in the log; z_i and alpha_i for the log come from the same CasADi graph `<name>_errors`
is printed from.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from fogen.codegen.binding import open_library
from fogen.codegen.pipeline import Build, BuildOptions, run_graph
from fogen.design.model import PlantModel, SimulationModel
from fogen.core.errors import FogenError
from fogen.fractional.caputo import ReferenceSignal
from fogen.frontend.schema import simulation_size_problem
from fogen.simulation.outputs import plot, read_csv, sidecar_path, write_csv  # noqa: F401  (re-exported)
from fogen.simulation import sensor
from fogen.simulation.diagnostics import run_warnings

if TYPE_CHECKING:
    from fogen.codegen.emit import EmittedCode
    from fogen.design.derive import Derivation

DIVERGENCE_BOUND = 1e8      # |state| beyond this stops the run
MODES = ("sampled", "joint")
DR_METHODS = ("exact", "on-target")     # D^alpha r: closed form / quadrature, or <name>_ref_step
#: what integrates the joint loop: "pece" = the emitted C (fixed-memory product-trapezoidal PECE);
#: the implicit references (fogen.simulation.implicit): "implicit" = fractional backward Euler,
#: "implicit-trapezoid" = the product trapezoid's corrector solved by Newton
SOLVERS = ("pece", "implicit", "implicit-trapezoid")
#: SimulationResult.outcome: diverged (stopped: non-finite or |x| > DIVERGENCE_BOUND), else step_error
#: (sampled mode: <name>_step refused samples, an ERR_* status: u held there, the run went on), else ok
RUN_STATUSES = ("ok", "diverged", "step_error")


@dataclass
class SimulationResult:
    name: str
    columns: list[str]             # CSV header
    data: np.ndarray               # one row per accepted node
    n: int
    est_names: list[str]
    stopped: str | None = None     # why the run ended early, if it did
    wall_time: float = 0.0
    dr_method: str = ""
    notes: list[str] = field(default_factory=list)
    mode: str = "joint"            # sampled | joint
    h: float = 0.0                 # controller sampling period
    substeps: int | None = None    # plant nodes per sample (sampled mode)
    solver: str = ""               # what integrated the plant
    solver_id: str = "pece"        # one of SOLVERS
    logged: str = "nodes"          # rows: "nodes" (every integration node) | "samples" (sampled mode: t = k h)
    status: np.ndarray | None = None   # sampled: status of the last sample, per row
    step_errors: dict[str, tuple[int, float]] = field(default_factory=dict)   # ERR_* -> (samples, first t)
    noise: np.ndarray | None = None    # sampled: the measurement noise of each sample (samples x n), if any
    sensor: dict | None = None         # the noise's std, seed and quantum (fogen.simulation.sensor.describe)
    warnings: list = field(default_factory=list)   # RunWarning (fogen.simulation.diagnostics)

    @property
    def outcome(self) -> str:
        """One of RUN_STATUSES (BEYOND_HORIZON is a note only)."""
        return "diverged" if self.stopped else "step_error" if self.step_errors else "ok"

    def step_error_text(self) -> str:
        return "; ".join(f"{self.name}_step returned {name} at {count} samples from t = {first:.6g}"
                         for name, (count, first) in self.step_errors.items())

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    @property
    def t(self) -> np.ndarray:
        return self.column("t")

    def summary(self) -> str:
        z1 = self.column("z1")
        u = self.column("u")
        msg = (f"{self.name} ({self.mode}): t_end = {self.t[-1]:.6g}, final |z1| = {abs(z1[-1]):.3e}, "
               f"sup |u| = {np.max(np.abs(u)):.4g}, wall time {self.wall_time:.2f} s")
        msg += f" -- STOPPED: {self.stopped}" if self.stopped else ""
        msg += f" -- STEP ERRORS: {self.step_error_text()}" if self.step_errors else ""
        return msg + (" -- WARNINGS: " + "; ".join(w.message for w in self.warnings) if self.warnings else "")

    def sidecar(self) -> dict:
        """What the CSV's companion <csv>.json records about the run."""
        return {"name": self.name, "mode": self.mode, "h": self.h, "substeps": self.substeps,
                "plant_step": self.h / self.substeps if self.substeps else self.h, "solver": self.solver,
                "solver_id": self.solver_id, "logged": self.logged,
                "rows": int(len(self.data)), "t_end": float(self.t[-1]) if len(self.data) else 0.0,
                "stopped": self.stopped, "status": self.outcome,
                "step_errors": {k: {"samples": c, "first_t": t} for k, (c, t) in self.step_errors.items()},
                "dr_method": self.dr_method, "columns": self.columns, "noise": self.sensor,
                "warnings": [w.record() for w in self.warnings]}


class _Progress:
    """A one-line progress bar on stderr for runs longer than a second."""

    def __init__(self, total: float, enabled: bool):
        self.total, self.enabled = total, enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.shown = False

    def update(self, t: float) -> None:
        now = time.perf_counter()
        if not self.enabled or now - self.t0 < 1.0 or now - self.last < 0.1:
            return
        self.last, self.shown = now, True
        frac = min(t / self.total, 1.0)
        bar = "#" * int(30 * frac)
        print(f"\rsimulating [{bar:<30}] {100 * frac:5.1f}%  t = {t:.4g}", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.shown:
            print(file=sys.stderr)


@dataclass(frozen=True)
class _ModelOnly:
    """What the emitted-C drivers read of a derivation: its model (a Build's, underived)."""

    model: PlantModel


def simulate(ctrl: Derivation | Build, code: EmittedCode | None = None, *, t_end: float | None = None,
             uncontrolled: bool = False, progress: bool = True, mode: str = "joint",
             substeps: int | None = None, plant: SimulationModel | None = None,
             dr: str = "exact", solver: str = "pece", samples_only: bool = False,
             gains=None) -> SimulationResult:
    """The closed loop of the model's simulation section through the emitted C: of a
    fogen.codegen.pipeline.Build (code None: its emitted files; a cached build neither derives
    nor emits), or of a derivation and its emitted code.

    mode "sampled": the shipped <name>_step with a held u and the plant on h / substeps
    (substeps: default the code's; another value re-emits the C with it); "joint": plant
    and controller integrated together (the paper's continuous-time loop).
    plant: another simulation section (theta, x0, initial estimates, r, d) for the same
    controller build, e.g. one case of a sweep; default the model's own.
    dr: "exact" (default) or "on-target": D^alpha r from the samples of r by the emitted
    <name>_ref_step, as firmware computes it (sampled mode only).
    solver (mode "joint" only): "pece" the emitted C driver, "implicit" / "implicit-trapezoid"
    the Newton-solved implicit product rules of fogen.simulation.implicit (the continuous-time
    reference, in Python on the build's CasADi graphs).
    samples_only (mode "sampled"): log only the sample nodes t = k h (u is held between them,
    so TV(u) is the same), not every plant node: long runs in a tenth of the memory.
    gains: a runtime-gain build's gains (gain_vector: layout <NAME>_GAIN_* or name -> value;
    default the build's defaults); the drivers refuse gains check_gains refuses."""
    if mode not in MODES:
        raise FogenError(f"unknown simulation mode {mode!r} (one of {', '.join(MODES)})")
    if dr not in DR_METHODS:
        raise FogenError(f"unknown D^alpha r method {dr!r} (one of {', '.join(DR_METHODS)})")
    if dr == "on-target" and mode != "sampled":
        raise FogenError("dr 'on-target' needs mode 'sampled' (the joint driver has no samples of r)")
    if solver not in SOLVERS:
        raise FogenError(f"unknown solver {solver!r} (one of {', '.join(SOLVERS)})")
    if solver != "pece" and mode != "joint":
        raise FogenError(f"solver {solver!r} integrates the joint continuous-time loop: it needs mode 'joint'")
    build = None
    if isinstance(ctrl, Build):                 # its files are taken after the checks below
        build = ctrl
        ctrl = build.derivation if solver != "pece" else _ModelOnly(build.model)
    elif code is None:
        raise FogenError("simulate: give a Build, or a derivation and its emitted code")
    if plant is not None:
        ctrl = dataclasses.replace(ctrl, model=dataclasses.replace(ctrl.model, simulation=plant))
    m = ctrl.model
    if m.simulation is None:
        raise FogenError(f"{m.name}: the spec has no `simulation` section (theta, x0, t_end, h)")
    sensor.check_mode(m.simulation.noise, mode, solver, m.name)
    if m.h is None or (code is not None and (code.manifest is None or code.manifest.h is None)):
        raise FogenError(f"{m.name}: the build has no controller step (no sampling period)")
    horizon = float(t_end if t_end is not None else m.simulation.t_end)
    built_substeps = build.substeps if build is not None else code.manifest.substeps
    if mode == "sampled":                       # before anything is emitted or allocated
        problem = simulation_size_problem(horizon, m.h, substeps or built_substeps, not samples_only)
        if problem:
            raise FogenError(f"{m.name}: {problem}")
    resubstep = mode == "sampled" and substeps is not None and substeps != built_substeps
    if build is not None:
        code = (build.with_options(substeps=substeps) if resubstep else build).emitted
    elif resubstep:
        code = Build(None, BuildOptions(code.precision, code.manifest.history, substeps), derivation=ctrl).code
    g = gain_vector(code, gains)
    if solver != "pece":
        if g is not None:
            raise FogenError(f"{m.name}: solver {solver!r} runs on constant-gain builds only (this build has "
                             "runtime gains)")
        res = _run_joint_implicit(ctrl, code, horizon, uncontrolled, solver)
    elif mode == "sampled":
        res = _run_sampled(ctrl, code, horizon, uncontrolled, progress, g, samples_only,
                           on_target=dr == "on-target")
    else:
        res = _run_joint(ctrl, code, horizon, uncontrolled, progress, g)
    res.warnings = run_warnings(res, m, code.manifest, g)
    return res


def gain_vector(code: EmittedCode, gains=None) -> np.ndarray | None:
    """The gain vector of a runtime-gain build (None for a constant-gain one): `gains` as a
    sequence in the layout <NAME>_GAIN_*, or a mapping name -> value over the defaults
    (Manifest.gain_vector: an off-diagonal Gamma_i entry sets its mirror too)."""
    slots = code.manifest.gains if code.manifest is not None else ()
    if not slots:
        if gains is not None:
            raise FogenError(f"{code.name}: gains given, but the build has constant gains (build with "
                             "--runtime-gains / design.runtime_gains: true)")
        return None
    if gains is None:
        return np.array(code.manifest.gain_defaults())
    if isinstance(gains, dict):
        return np.array(code.manifest.gain_vector(gains))
    out = np.asarray(gains, dtype=float).ravel()
    if out.size != len(slots):
        raise FogenError(f"{code.name}: {len(slots)} gains needed (layout {code.name.upper()}_GAIN_*), got {out.size}")
    return out


def _signals(ctrl: Derivation):
    """r (with D^alpha r) and d of the model's simulation section: the sampled driver's cache
    (fogen.simulation.sampled.signals), so both drivers build them once per process."""
    from fogen.simulation.sampled import signals     # it imports this module

    return signals(ctrl)


def _start(ctrl: Derivation, dtype):
    sim = ctrl.model.simulation
    return (np.array([float(v) for v in sim.x0], dtype=dtype), np.array([float(v) for v in sim.est0], dtype=dtype),
            np.array([float(v) for v in sim.theta], dtype=dtype))


_REFERENCE_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
_REFERENCE_CACHE_SIZE = 8


def reference_values(ref, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """r and D^alpha r at `times`, remembered per process for the last few (signal, times):
    the Caputo derivative of sin(0.5 t) at the 40001 nodes of a 40 s sampled run costs
    0.6 s (Mittag-Leffler evaluations), several times the closed loop, and a sweep repeats it
    for every case. Read-only arrays; the same values as computing them again."""
    import hashlib

    import sympy as sp

    if not isinstance(ref, ReferenceSignal):      # another signal object: no key to remember it by
        return np.asarray(ref.value(times), dtype=np.float64), np.asarray(ref.caputo(times), dtype=np.float64)
    key = (ref.method, repr(ref.tolerance), sp.srepr(ref.expr), sp.srepr(ref.alpha),
           hashlib.sha256(np.ascontiguousarray(times, dtype=np.float64).tobytes()).hexdigest())
    hit = _REFERENCE_CACHE.get(key)
    if hit is None:
        hit = tuple(np.asarray(v, dtype=np.float64) for v in (ref.value(times), ref.caputo(times)))
        for v in hit:
            v.setflags(write=False)
        if len(_REFERENCE_CACHE) >= _REFERENCE_CACHE_SIZE:
            _REFERENCE_CACHE.pop(next(iter(_REFERENCE_CACHE)))
        _REFERENCE_CACHE[key] = hit
    return hit


def _stop_reason(row_vals, names, n: int, t: float) -> str:
    bad = [c for c, v in zip(names, row_vals) if not np.isfinite(v)]
    if bad:
        return f"non-finite {', '.join(bad)} at t = {t:.6g}"
    x = row_vals[names.index("x1"):names.index("x1") + n]
    which = [f"x{i + 1}" for i in np.flatnonzero(np.abs(x) > DIVERGENCE_BOUND)]
    return f"{', '.join(which)} beyond {DIVERGENCE_BOUND:g} at t = {t:.6g} (diverged)"


def _run_joint(ctrl: Derivation, code: EmittedCode, t_end: float, uncontrolled: bool,
               progress: bool, gains: np.ndarray | None = None) -> SimulationResult:
    t0 = time.perf_counter()
    m = ctrl.model
    n = m.n
    lib = open_library(code)
    dtype = lib.dtype
    sim_struct = lib.struct("sim")
    ref, dist = _signals(ctrl)
    x0, est0, theta = _start(ctrl, dtype)

    times = node_times(code, t_end, lib)
    r_v, dr_v = reference_values(ref, times)
    inputs = np.ascontiguousarray(np.column_stack([r_v, dr_v, dist(times)]), dtype=dtype)
    r0, dr0, d0 = (float(v) for v in inputs[0])
    status = lib.sim_init(sim_struct, x0, est0, theta, r0, dr0, d0, 0 if uncontrolled else 1,
                          *_gain_args(lib, gains))
    if status != 0:
        raise FogenError(f"{m.name}_sim_init failed with status {_status_name(code, status)}")

    width = code.sizes["SIM_LOG"]
    log = np.zeros((len(times), width), dtype=dtype)        # rows: [u, x, est] as sim_read writes them
    lib.sim_read(sim_struct, log[0])
    bar = _Progress(t_end, progress)
    stopped = None
    done = 1
    chunk = 2000
    names = ["u", *(f"x{i}" for i in range(1, n + 1)), *(s.name for s in m.estimates)]
    while done < len(times):
        want = min(chunk, len(times) - done)
        got = int(lib.sim_run(sim_struct, want, inputs[done:], log[done:], DIVERGENCE_BOUND))
        done += got
        if got < want or not np.all(np.isfinite(log[done - 1])):
            stopped = _stop_reason(log[done - 1], names, n, times[done - 1])
            break
        bar.update(times[done - 1])
    bar.close()
    wall = time.perf_counter() - t0
    log, times, inputs = log[:done].astype(np.float64), times[:done], inputs[:done].astype(np.float64)
    u, x, est = log[:, 0], log[:, 1:1 + n], log[:, 1 + n:]
    notes = []
    low_gain = _below_g_min(code, x)
    if low_gain.size and not uncontrolled:
        # the firmware's <name>_step returns ERR_GAIN there and holds u; the joint driver does not
        notes.append(f"|g(x)| < G_MIN = {code.manifest.g_min:g} at {low_gain.size} nodes from t = "
                     f"{times[low_gain[0]]:.6g}: the controller step would return ERR_GAIN and hold u there, "
                     "while this joint simulation divided by g (mode sampled follows the firmware)")
    if abs(float(m.simulation.h) - m.h) > 1e-12 * m.h:
        notes.append(f"integrated at the controller's sampling period h = {m.h:g} (the integrator's tables), "
                     f"not simulation.h = {float(m.simulation.h):g}")
    return _result(ctrl, code, times, x, u, inputs, est, stopped, wall, ref, notes, "joint", None,
                   f"fixed-memory product-trapezoidal PECE of [x; est], step h = {m.h:g}, graded start-up", gains)


def _run_joint_implicit(ctrl: Derivation, code: EmittedCode, t_end: float, uncontrolled: bool,
                        solver: str) -> SimulationResult:
    from fogen.simulation.implicit import RULES, describe, run_joint_implicit

    t0 = time.perf_counter()
    rule = RULES[solver]
    ref, dist = _signals(ctrl)

    def signals(times):
        return np.column_stack([*reference_values(ref, times), dist(times)])

    times, x, u, inputs, est, stopped, notes = run_joint_implicit(ctrl, code, t_end, uncontrolled, rule,
                                                                 DIVERGENCE_BOUND, signals)
    res = _result(ctrl, code, times, x, u, inputs, est, stopped, time.perf_counter() - t0, ref, notes, "joint",
                  None, describe(rule, float(ctrl.model.h)))
    res.solver_id = solver
    return res


def _run_sampled(ctrl: Derivation, code: EmittedCode, t_end: float, uncontrolled: bool,
                 progress: bool, gains: np.ndarray | None = None, samples_only: bool = False,
                 on_target: bool = False) -> SimulationResult:
    from fogen.simulation.sampled import run_sampled     # it imports this module's helpers

    return run_sampled(ctrl, code, t_end, uncontrolled, progress, gains, samples_only, on_target)


def _status_name(code: EmittedCode, status: int) -> str:
    names = {v: k for k, v in code.manifest.status.items()}
    return f"{names[status]} ({status})" if status in names else str(status)


def _gain_args(lib, gains: np.ndarray | None) -> tuple:
    """The trailing gains argument of sim_init / smp_init in a runtime-gain build."""
    return () if gains is None else (lib.as_array(gains),)


def _result(ctrl, code, times, x, u, inputs, est, stopped, wall, ref, notes, mode, substeps, solver,
            gains: np.ndarray | None = None, errors: tuple | None = None):
    """The SimulationResult of a run's arrays; errors: (z, alpha) of the rows if computed
    already, else through fogen.simulation.sampled.errors (the one evaluation of the graph)."""
    from fogen.simulation.sampled import errors as row_errors     # it imports this module

    m = ctrl.model
    n = m.n
    zs, alphas = errors if errors is not None else row_errors(code, x, inputs[:, 0], inputs[:, 1], est, n, gains)
    est_names = [s.name for s in m.estimates]
    columns = (["t"] + [f"x{i}" for i in range(1, n + 1)] + ["u", "r", "dr", "d"]
               + [f"z{i}" for i in range(1, n + 1)] + [f"alpha{i}" for i in range(1, n)] + est_names)
    data = np.column_stack([times, x, u, inputs, zs, alphas, est])
    return SimulationResult(
        name=m.name, columns=columns, data=data, n=n, est_names=est_names, stopped=stopped, wall_time=wall,
        dr_method=f"D^alpha r: {ref.method}" + (f" (tolerance {ref.tolerance:g})" if ref.method != "exact" else ""),
        notes=notes, mode=mode, h=float(m.h), substeps=substeps, solver=solver)


_MAPPED: dict[tuple[int, int], tuple] = {}


def _mapped(fn, rows: int):
    """fn.map(rows), remembered for the last few (function, rows): building the map of a
    40001-node run costs about as much as evaluating it, and a sweep repeats it per case."""
    key = (id(fn), rows)
    hit = _MAPPED.get(key)
    if hit is None or hit[0] is not fn:
        if len(_MAPPED) >= 8:
            _MAPPED.pop(next(iter(_MAPPED)))
        hit = _MAPPED[key] = (fn, fn.map(rows))
    return hit[1]


def node_times(code: EmittedCode, t_end: float, lib=None) -> np.ndarray:
    """The joint driver's nodes in [0, t_end], as the C computes them (<name>_sim_times):
    graded start-up substeps, then k h."""
    lib = lib or open_library(code)
    h = code.manifest.h
    sub = next(s for s in code.manifest.schemes if s.instance == "sim")
    n = int(np.floor(t_end / h * (1 + 1e-12))) + 64 + (16 if sub.graded_startup else 0)
    t = np.zeros(n, dtype=lib.dtype)
    lib.sim_times(n, t)
    t = t.astype(np.float64)
    return t[t <= t_end * (1 + 1e-12)]


def _below_g_min(code: EmittedCode, x) -> np.ndarray:
    """Rows of x where |g(x)| < G_MIN (the step's ERR_GAIN test), via the input_gain graph."""
    g_min = code.manifest.g_min if code.manifest is not None else None
    if g_min is None or x.shape[0] == 0:
        return np.zeros(0, dtype=int)
    fn = run_graph(code, "input_gain").function
    g = np.array(_mapped(fn, x.shape[0])(x.T)).ravel()
    return np.flatnonzero(~(np.abs(g) >= g_min))

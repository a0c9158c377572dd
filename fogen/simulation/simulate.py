"""Stage 5: closed-loop simulation through the emitted C.

Plant and controller form one commensurate system D^alpha X = F(t, X),
X = [x; est] (docs/method.md#closed-loop-simulation), integrated by the same
fixed-memory fractional integrator the target uses, in C: `<name>_sim_*`
calls `<name>_plant_rhs` and `<name>_control_law`, so what is simulated is
what ships. Python only supplies r, D^alpha r and d at the integrator's node
times, reads the state back and writes the CSV and the plots; z_i and alpha_i
for the log come from the same CasADi graph `<name>_errors` is printed from.
"""

from __future__ import annotations

import csv
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fogen.codegen.binding import bind
from fogen.toolchain.cbuild import compile_shared, load
from fogen.design.derive import Controller
from fogen.design.model import SimulationModel
from fogen.codegen.emit import EmittedCode
from fogen.core.errors import FogenError
from fogen.fractional.fixed_memory import design_scheme
from fogen.fractional.caputo import reference_signal, signal_function

DIVERGENCE_BOUND = 1e8      # |state| beyond this stops the run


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

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    @property
    def t(self) -> np.ndarray:
        return self.column("t")

    def summary(self) -> str:
        z1 = self.column("z1")
        u = self.column("u")
        msg = (f"{self.name}: t_end = {self.t[-1]:.6g}, final |z1| = {abs(z1[-1]):.3e}, "
               f"sup |u| = {np.max(np.abs(u)):.4g}, wall time {self.wall_time:.2f} s")
        return msg + (f" -- STOPPED: {self.stopped}" if self.stopped else "")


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


def simulate(ctrl: Controller, code: EmittedCode, *, t_end: float | None = None,
             uncontrolled: bool = False, progress: bool = True,
             plant: SimulationModel | None = None) -> SimulationResult:
    """The closed loop of the model's simulation section through the emitted C.
    `plant`: another simulation section (theta, x0, initial estimates, r, d) for the same
    controller build, e.g. one case of a sweep; default the model's own."""
    t0 = time.perf_counter()
    m = ctrl.model
    sim = plant if plant is not None else m.simulation
    if sim is None:
        raise FogenError(f"{m.name}: the spec has no `simulation` section (theta, x0, t_end, h)")
    n, n_est = m.n, m.n_est
    t_end = float(t_end if t_end is not None else sim.t_end)
    lib = bind(load(compile_shared(code.files, f"{m.name}.c")), code.manifest)
    dtype = lib.dtype
    p = m.name
    sim_struct = lib.struct("sim")

    ref = reference_signal(sim.r, m.alpha)
    dist = signal_function(sim.d)
    x0 = np.array([float(v) for v in sim.x0], dtype=dtype)
    est0 = np.array([float(v) for v in sim.est0], dtype=dtype)
    theta = np.array([float(v) for v in sim.theta], dtype=dtype)

    # r, D^alpha r and d at every node, evaluated once (vectorised)
    times = node_times(ctrl, t_end)
    inputs = np.ascontiguousarray(np.column_stack([ref.value(times), ref.caputo(times), dist(times)]), dtype=dtype)
    r0, dr0, d0 = (float(v) for v in inputs[0])
    status = lib.sim_init(sim_struct, x0, est0, theta, r0, dr0, d0, 0 if uncontrolled else 1)
    if status != 0:
        raise FogenError(f"{p}_sim_init failed with status {status}")
    if abs(float(lib.sim_next_time(sim_struct)) - times[min(1, len(times) - 1)]) > 1e-9 * max(1.0, times[-1]):
        raise FogenError("internal: the C integrator's nodes differ from node_times()")

    width = 1 + n + n_est
    log = np.zeros((len(times), width), dtype=dtype)        # rows: [u, x, est] as sim_read writes them
    lib.sim_read(sim_struct, log[0])
    bar = _Progress(t_end, progress)
    stopped = None
    done = 1
    chunk = 2000
    while done < len(times):
        want = min(chunk, len(times) - done)
        got = int(lib.sim_run(sim_struct, want, inputs[done:], log[done:], DIVERGENCE_BOUND))
        done += got
        last = log[done - 1]
        if got < want or not np.all(np.isfinite(last)):
            t = times[done - 1]
            bad = [c for c, v in zip(["u", *(f"x{i}" for i in range(1, n + 1)), *(s.name for s in m.estimates)],
                                     last) if not np.isfinite(v)]
            if bad:
                stopped = f"non-finite {', '.join(bad)} at t = {t:.6g}"
            else:
                which = [f"x{i + 1}" for i in np.flatnonzero(np.abs(last[1:1 + n]) > DIVERGENCE_BOUND)]
                stopped = f"{', '.join(which)} beyond {DIVERGENCE_BOUND:g} at t = {t:.6g} (diverged)"
            break
        bar.update(times[done - 1])
    bar.close()
    wall = time.perf_counter() - t0
    log, times, inputs = log[:done].astype(np.float64), times[:done], inputs[:done].astype(np.float64)
    u, x, est = log[:, 0], log[:, 1:1 + n], log[:, 1 + n:]
    zs, alphas = _errors(code, x, inputs[:, 0], inputs[:, 1], est, n)
    est_names = [s.name for s in m.estimates]
    columns = (["t"] + [f"x{i}" for i in range(1, n + 1)] + ["u", "r", "dr", "d"]
               + [f"z{i}" for i in range(1, n + 1)] + [f"alpha{i}" for i in range(1, n)] + est_names)
    data = np.column_stack([times, x, u, inputs, zs, alphas, est])
    notes = []
    low_gain = _below_g_min(code, x)
    if low_gain.size and not uncontrolled:
        # the firmware's <name>_step returns ERR_GAIN there and holds u; the joint driver does not (yet)
        notes.append(f"|g(x)| < G_MIN = {code.manifest.g_min:g} at {low_gain.size} nodes from t = "
                     f"{times[low_gain[0]]:.6g}: the controller step would return ERR_GAIN and hold u there, "
                     "while this simulation divided by g")
    if abs(float(sim.h) - m.h) > 1e-12 * m.h:
        notes.append(f"integrated at the controller's sampling period h = {m.h:g} (the integrator's tables), "
                     f"not simulation.h = {float(sim.h):g}")
    return SimulationResult(
        name=p, columns=columns, data=data, n=n, est_names=est_names, stopped=stopped, wall_time=wall,
        dr_method=f"D^alpha r: {ref.method}" + (f" (tolerance {ref.tolerance:g})" if ref.method != "exact" else ""),
        notes=notes)


def _below_g_min(code: EmittedCode, x) -> np.ndarray:
    """Rows of x where |g(x)| < G_MIN (the step's ERR_GAIN test), via the input_gain graph."""
    g_min = code.manifest.g_min if code.manifest is not None else None
    if g_min is None or x.shape[0] == 0:
        return np.zeros(0, dtype=int)
    fn = next(f for f in code.functions if f.name == "input_gain").function
    g = np.array(fn.map(x.shape[0])(x.T)).ravel()
    return np.flatnonzero(~(np.abs(g) >= g_min))


def _errors(code: EmittedCode, x, r, dr, est, n: int):
    """z_i and alpha_i of every row, through the `errors` graph (CasADi map)."""
    fn = next(f for f in code.functions if f.name == "errors").function
    rows = x.shape[0]
    out = fn.map(rows)(x.T, r[None, :], dr[None, :], est.T)
    out = out if isinstance(out, (list, tuple)) else [out]
    zs = np.array(out[0]).T
    alphas = np.array(out[1]).T if n > 1 else np.zeros((rows, 0))
    return zs, alphas


def node_times(ctrl: Controller, t_end: float) -> np.ndarray:
    """The integrator's nodes in [0, t_end]: graded start-up substeps, then k h
    (the same sequence as <name>_sim_next_time)."""
    m = ctrl.model
    scheme = design_scheme(m.alpha, m.h, m.horizon, m.tol, graded_startup=True)
    if scheme.classical:
        return np.arange(0, int(np.floor(t_end / m.h * (1 + 1e-12))) + 1) * m.h
    st = scheme.startup(True)
    start = np.array(st.tau, dtype=float)
    k_last = int(np.floor(t_end / m.h * (1 + 1e-12)))
    rest = np.arange(st.nb + 1, k_last + 1) * m.h
    times = np.concatenate([start, rest])
    return times[times <= t_end * (1 + 1e-12)]


def write_csv(result: SimulationResult, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(result.columns)
        for row in result.data:
            w.writerow([repr(float(v)) for v in row])
    return path


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(v) for v in r] for r in rows[1:]])


def plot(result: SimulationResult, out_dir: Path, suffix: str = "") -> list[Path]:
    """PNG plots: states and reference; z_i; u; estimates (figures: fogen.simulation.figures)."""
    from fogen.simulation.figures import figures

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures(result).items():
        path = out_dir / f"{result.name}{suffix}_{name}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths

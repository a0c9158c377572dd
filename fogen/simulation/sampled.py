"""The sampled driver in process (mode "sampled" of fogen.simulation.simulate): a warm run in
milliseconds (issue 21 item 2), the same numbers, bit for bit, as the per-chunk loop it
replaces (tests/test_sampled_fast_path.py compares the two; that loop is kept in
tests/support/sampled_reference.py).

What a run costs, and where it went (benchmarks/bench_sampled_run.py measures it):

  - the library: compiled, digest-checked, loaded and bound once per build and process
    (`library`), not hashed and checked again for every run;
  - the signals: r, D^alpha r and d (fogen.fractional.caputo reference_signal and
    signal_function: sympy, lambdify) built once per (r, alpha, d) and process, found again
    by the identity of the model's expressions (no srepr per run); their values at the
    node times evaluated once per grid (`_grid`: reference_values, d) and process;
  - the loop: the emitted C `<name>_smp_run` (or `_smp_run_ref`, D^alpha r on the target)
    over every sample in one call (or a few, when only the samples are logged or a
    progress bar is shown);
  - z_i and alpha_i of the log: the build's CasADi `errors` graph mapped over blocks of
    ERRORS_BLOCK rows and evaluated on the log's own buffers (casadi.FunctionBuffer: no
    conversion of the arguments, one map per graph instead of one per row count), each
    row the same evaluation of the same graph as before.

What stays: the first run of a signal computes D^alpha r at every node it logs (the
Mittag-Leffler sums of a closed form: about 2 s for the 40001 nodes of a 40 s run at
h / 10; 0.2 s for its 4001 samples), once per process.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from typing import TYPE_CHECKING

import numpy as np
import sympy as sp

from fogen.codegen.binding import Library, open_library
from fogen.codegen.pipeline import run_graph
from fogen.codegen.signatures import refused, status_codes
from fogen.core.errors import FogenError
from fogen.fractional.caputo import reference_signal, signal_function
from fogen.simulation import sensor
from fogen.simulation.graph_rows import RowProgram
from fogen.simulation.simulate import (DIVERGENCE_BOUND, SimulationResult, _gain_args, _mapped, _Progress, _result,
                                       _start, _status_name, _stop_reason, reference_values)

if TYPE_CHECKING:
    from fogen.codegen.emit import EmittedCode
    from fogen.codegen.pipeline import EmittedFiles
    from fogen.design.derive import Derivation

#: plant nodes per call of the C loop when only the samples are logged (the buffer: this many rows)
SAMPLES_ONLY_BUFFER = 16384
#: plant nodes per call while a progress bar is shown (it is redrawn between calls)
PROGRESS_CHUNK = 4000
#: rows per evaluation of the mapped `errors` graph (runs with fewer rows map their own count)
ERRORS_BLOCK = 4096

_LOCK = threading.Lock()
_LIBRARIES: OrderedDict[int, tuple[dict, Library]] = OrderedDict()
_SIGNALS: OrderedDict[tuple, tuple] = OrderedDict()
_SIGNALS_BY_ID: OrderedDict[tuple, tuple] = OrderedDict()
_GRIDS: OrderedDict[tuple, tuple] = OrderedDict()
_KEEP = 8                                   # entries per cache


def _remember(cache: OrderedDict, key, value):
    with _LOCK:
        cache[key] = value
        cache.move_to_end(key)
        while len(cache) > _KEEP:
            cache.popitem(last=False)
    return value


def library(code: EmittedCode | EmittedFiles) -> Library:
    """The build's library (fogen.codegen.binding.open_library: compile cache, digest checks,
    bound from the manifest), once per build and process: the entry holds the build's files
    dict, so a new build is never mistaken for an old one whose id it reuses."""
    hit = _LIBRARIES.get(id(code.files))
    if hit is not None and hit[0] is code.files:
        return hit[1]
    return _remember(_LIBRARIES, id(code.files), (code.files, open_library(code)))[1]


def signals(ctrl: Derivation):
    """(r and D^alpha r: a ReferenceSignal, d: a vectorised function of t) of the model's
    simulation section, built once per (r, alpha, d) and process. Found by the identity of
    the three expressions first (the entry holds them, so their ids are not reused while it
    lives), else by their srepr (an equal expression of another model: a sweep's case)."""
    m = ctrl.model
    exprs = (m.simulation.r, m.alpha, m.simulation.d)
    ids = tuple(id(e) for e in exprs)
    hit = _SIGNALS_BY_ID.get(ids)
    if hit is not None and all(a is b for a, b in zip(hit[0], exprs)):
        return hit[1]
    key = tuple(sp.srepr(e) for e in exprs)
    value = _SIGNALS.get(key)
    if value is None:
        value = _remember(_SIGNALS, key, (reference_signal(exprs[0], exprs[1]), signal_function(exprs[2])))
    return _remember(_SIGNALS_BY_ID, ids, (exprs, value))[1]


class _Grid:
    """The node times of smp_times for `nodes` nodes, d there, r and D^alpha r at the samples
    (and, once asked for, at every node): read-only, once per (build, nodes, signals)."""

    def __init__(self, lib: Library, nodes: int, S: int, ref, dist):
        times = np.zeros(nodes, dtype=lib.dtype)
        lib.smp_times(nodes, times)
        self.times = times.astype(np.float64)
        self.d = np.asarray(dist(self.times), dtype=np.float64)
        for v in (self.times, self.d):
            v.setflags(write=False)
        self.ref = ref
        self.at_samples = reference_values(ref, self.times[::S])
        self._at_nodes = None

    def at_nodes(self):
        if self._at_nodes is None:
            self._at_nodes = reference_values(self.ref, self.times)
        return self._at_nodes


def _grid(lib: Library, files: dict, nodes: int, S: int, ref, dist) -> _Grid:
    key = (id(files), nodes, id(ref), id(dist))
    hit = _GRIDS.get(key)
    if hit is not None and hit[0] is files and hit[1] is ref and hit[2] is dist:
        return hit[3]
    return _remember(_GRIDS, key, (files, ref, dist, _Grid(lib, nodes, S, ref, dist)))[3]


_PROGRAMS: OrderedDict[int, tuple] = OrderedDict()


def _row_program(fn) -> RowProgram | None:
    hit = _PROGRAMS.get(id(fn))
    if hit is not None and hit[0] is fn:
        return hit[1]
    return _remember(_PROGRAMS, id(fn), (fn, RowProgram.of(fn)))[1]


def errors(code: EmittedCode | EmittedFiles, x, r, dr, est, n: int, gains: np.ndarray | None = None):
    """z_i and alpha_i of every row through the `errors` graph, CasADi's values bit for bit (the
    map of the graph over the rows: tests/support/sampled_reference.py), for both drivers: a graph of
    exactly rounded operations as one numpy program over all rows
    (fogen.simulation.graph_rows); any other graph mapped over ERRORS_BLOCK
    rows, evaluated in place on row-major (rows, k) arrays, which are the column-major
    (k, rows) arguments of the map; the last block padded with copies of the last row (its
    extra rows are dropped). Sparse arguments or results: the map called as before."""
    graph = run_graph(code, "errors")
    rows = x.shape[0]
    args = [np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(r, dtype=np.float64)[:, None],
            np.ascontiguousarray(dr, dtype=np.float64)[:, None], np.ascontiguousarray(est, dtype=np.float64)]
    fn = graph.function
    program = _row_program(fn)
    if "gains" in graph.inputs:
        every_row = np.broadcast_to(np.asarray(gains, dtype=np.float64), (rows, len(gains)))
        args.append(every_row if program is not None else np.ascontiguousarray(every_row))
    if program is not None and rows:                 # the same bits, without CasADi's per-row loop
        out = program(args, rows)
        return out[0], out[1] if n > 1 else np.zeros((rows, 0))
    wanted = 2 if n > 1 else 1
    dense = (all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in()))
             and all(fn.sparsity_out(i).is_dense() for i in range(wanted)))
    if not dense or rows == 0:
        out = _mapped(fn, rows)(*(a.T for a in args))
        out = out if isinstance(out, (list, tuple)) else [out]
        return np.array(out[0]).T, np.array(out[1]).T if n > 1 else np.zeros((rows, 0))
    block = min(rows, ERRORS_BLOCK)
    buffer, evaluate = _mapped(fn, block).buffer()
    results = [np.zeros((rows, fn.numel_out(i))) for i in range(wanted)]
    for start in range(0, rows, block):
        stop = min(start + block, rows)
        if stop - start == block:
            views = [a[start:stop] for a in args], [v[start:stop] for v in results]
        else:                   # the last block: padded
            pad = [np.concatenate([a[start:stop], np.repeat(a[-1:], block - (stop - start), axis=0)]) for a in args]
            views = pad, [np.zeros((block, v.shape[1])) for v in results]
        for i, a in enumerate(views[0]):
            buffer.set_arg(i, memoryview(a))
        for i, v in enumerate(views[1]):
            buffer.set_res(i, memoryview(v))
        evaluate()
        if buffer.ret() != 0:
            raise FogenError(f"{code.manifest.name}: evaluating the errors graph failed (return code {buffer.ret()})")
        if stop - start != block:
            for v, got in zip(results, views[1]):
                v[start:stop] = got[:stop - start]
    return results[0], results[1] if n > 1 else np.zeros((rows, 0))


def run_sampled(ctrl: Derivation, code: EmittedCode | EmittedFiles, t_end: float, uncontrolled: bool,
                progress: bool, gains: np.ndarray | None = None, samples_only: bool = False,
                on_target: bool = False) -> SimulationResult:
    """The sampled closed loop (fogen.simulation.simulate, mode "sampled")."""
    t0 = time.perf_counter()
    m = ctrl.model
    n = m.n
    S = int(code.manifest.substeps)
    lib = library(code)
    dtype = lib.dtype
    smp = lib.struct("smp")
    ref, dist = signals(ctrl)
    x0, est0, theta = _start(ctrl, dtype)

    n_samples = int(np.floor(t_end / m.h * (1 + 1e-12)))
    grid = _grid(lib, code.files, n_samples * S + 1, S, ref, dist)
    times, d_all = grid.times, grid.d
    # r and D^alpha r at the samples t = k h (what each step gets); d at every plant node
    refs = np.ascontiguousarray(np.column_stack(grid.at_samples), dtype=dtype)
    dists = np.ascontiguousarray(d_all, dtype=dtype)
    if on_target:               # D^alpha r from the samples: <name>_ref_step fills refs[:, 1]
        ref_state = lib.struct("ref")
        lib.ref_init(ref_state, float(refs[0, 0]))
        refs[:, 1] = 0.0        # D^alpha r(0) = 0 on the target; the rest is written by smp_run_ref
    noise = sensor.measurement_noise(m.simulation, n_samples + 1, n, dtype)    # row k: sample k (what step sees)
    status = lib.smp_init(smp, x0, est0, theta, float(refs[0, 0]), float(refs[0, 1]), float(dists[0]),
                          0 if uncontrolled else 1, None if noise is None else noise[0],
                          sensor.quantum(m.simulation), *_gain_args(lib, gains))
    if status != 0:
        raise FogenError(f"{m.name}_smp_init failed with status {_status_name(code, status)}")
    width = code.sizes["SMP_LOG"]
    # rows: [t, u, x, est, status]; samples_only: the sample nodes (and a last node where the run stopped)
    log = np.zeros((n_samples + 2 if samples_only else len(times), width), dtype=dtype)
    lib.smp_read(smp, log[0])
    bar = _Progress(t_end, progress)
    stopped = None
    done_s, done, rows = 0, 1, 1
    kept = [np.zeros(1, dtype=np.int64)]
    nodes_per_call = PROGRESS_CHUNK if bar.enabled else SAMPLES_ONLY_BUFFER if samples_only else len(times)
    chunk = max(1, nodes_per_call // S)
    buf = np.zeros((min(chunk, max(n_samples, 1)) * S, width), dtype=dtype) if samples_only else None
    names = ["t", "u", *(f"x{i}" for i in range(1, n + 1)), *(s.name for s in m.estimates), "status"]
    while done_s < n_samples:
        want = min(chunk, n_samples - done_s)
        target = buf if samples_only else log[done:]
        later = None if noise is None else noise[done_s + 1:]
        if on_target:
            got = int(lib.smp_run_ref(smp, ref_state, want, refs[done_s + 1:], dists[done_s * S + 1:], later,
                                      target, DIVERGENCE_BOUND))
        else:
            got = int(lib.smp_run(smp, want, refs[done_s + 1:], dists[done_s * S + 1:], later, target,
                                  DIVERGENCE_BOUND))
        if samples_only:        # the sample nodes of the call, and the node where it stopped
            idx = np.arange(S - 1, got, S)
            if got < want * S and (not idx.size or idx[-1] != got - 1):
                idx = np.append(idx, got - 1)
            log[rows:rows + idx.size] = buf[idx]
            kept.append(done + idx)
            rows += idx.size
        else:
            rows = done + got
        done += got
        done_s += want
        if got < want * S or not np.all(np.isfinite(log[rows - 1])):
            stopped = _stop_reason(log[rows - 1], names, n, float(log[rows - 1, 0]))
            break
        bar.update(float(log[rows - 1, 0]))
    bar.close()
    wall = time.perf_counter() - t0
    log = np.asarray(log[:rows], dtype=np.float64)
    keep = np.concatenate(kept) if samples_only else np.arange(done)
    complete = stopped is None and done == len(times)
    times = times[keep]
    if not np.array_equal(log[:, 0], times):
        raise FogenError("internal: the sampled driver's node times differ from smp_times()")
    if on_target:               # r at the logged nodes; dr: what each sample's step got, held until the next
        r_log, dr_log = np.asarray(ref.value(times), dtype=np.float64), refs[:, 1].astype(np.float64)[keep // S]
    elif complete:              # exact at the logged nodes: the grid's (the samples' when only they are logged)
        r_log, dr_log = grid.at_samples if samples_only else grid.at_nodes()
    else:                       # a run that stopped: at the nodes it reached
        r_log, dr_log = reference_values(ref, times)
    inputs = np.column_stack([r_log, dr_log, d_all[keep]])
    u, x, est = log[:, 1], log[:, 2:2 + n], log[:, 2 + n:2 + n + m.n_est]
    plant = code.manifest.schemes[[s.instance for s in code.manifest.schemes].index("plant")]
    res = _result(ctrl, code, times, x, u, inputs, est, stopped, wall, ref, [], "sampled", S,
                  f"{m.name}_step every h = {m.h:g} (zero-order hold); plant: fixed-memory product-trapezoidal "
                  f"PECE, step h / {S} = {plant.h:g}, plain start, {plant.modes} modes", gains,
                  errors=errors(code, x, inputs[:, 0], inputs[:, 1], est, n, gains))
    res.status = log[:, -1].astype(int)
    res.logged = "samples" if samples_only else "nodes"
    res.noise, res.sensor = None if noise is None else noise.astype(np.float64), sensor.describe(m.simulation)
    if on_target:
        res.dr_method = (f"D^alpha r: on-target, {m.name}_ref_step from the samples of r (fixed-memory L1, "
                         f"window {code.manifest.sizes['REF_WINDOW']}, {code.manifest.sizes['REF_MODES']} modes), "
                         "held between samples")
    _step_notes(res, code, m.name, times, 1 if samples_only else S)
    return res


def _step_notes(res: SimulationResult, code: EmittedCode | EmittedFiles, name: str, times: np.ndarray,
                stride: int) -> None:
    """res.step_errors and a note per status other than OK the step returned at the samples."""
    at_samples, sample_t = res.status[::stride], times[::stride]
    present = set(np.unique(at_samples).tolist())
    for status, value in code.manifest.status.items():
        if status == "OK" or value not in present:
            continue
        hits = np.flatnonzero(at_samples == value)
        if refused(status):
            res.step_errors[status] = (int(hits.size), float(sample_t[hits[0]]))
        meaning = status_codes(gains=True, guard=True).get(status, (value, "unknown status"))[1]
        res.notes.append(f"{name}_step returned {status} at {hits.size} samples from t = {sample_t[hits[0]]:.6g} "
                         f"({meaning})")


def clear_caches() -> None:
    """Forget the libraries, signals and grids this process holds (tests)."""
    with _LOCK:
        for cache in (_LIBRARIES, _SIGNALS, _SIGNALS_BY_ID, _GRIDS):
            cache.clear()


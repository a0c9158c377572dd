"""The sampled driver's Python loop as it was before issue 21 item 2 (branch pipeline, commit
9418b5f, unchanged through c7076af: fogen/simulation/simulate.py _run_sampled; the loop of
d71b9d7 but for open_library and run_graph), kept verbatim as the reference the fast path
(fogen/simulation/sampled.py) must reproduce: tests/test_sampled_fast_path.py compares the two.
Only its name, the imports and the uncached signals (_inputs) differ; _result is
fogen.simulation.simulate's, given z_i and alpha_i from _errors below: the CasADi map of the
run graph, as before (the product evaluates the graph in fogen.simulation.sampled.errors).
"""

from __future__ import annotations

import time

import numpy as np

from fogen.codegen.binding import open_library
from fogen.codegen.emit import EmittedCode
from fogen.codegen.pipeline import run_graph
from fogen.codegen.signatures import refused, status_codes
from fogen.core.errors import FogenError
from fogen.design.derive import Derivation
from fogen.fractional.caputo import reference_signal, signal_function
from fogen.simulation import sensor
from fogen.simulation.simulate import (DIVERGENCE_BOUND, SimulationResult, _gain_args, _mapped, _Progress, _result,
                                       _start, _status_name, _stop_reason, reference_values)


def _inputs(ctrl: Derivation):
    m = ctrl.model
    return reference_signal(m.simulation.r, m.alpha), signal_function(m.simulation.d)


def run_sampled_reference(ctrl: Derivation, code: EmittedCode, t_end: float, uncontrolled: bool,
                 progress: bool, gains: np.ndarray | None = None, samples_only: bool = False,
                 on_target: bool = False) -> SimulationResult:
    t0 = time.perf_counter()
    m = ctrl.model
    n = m.n
    S = int(code.manifest.substeps)
    lib = open_library(code)
    dtype = lib.dtype
    smp = lib.struct("smp")
    ref, dist = _inputs(ctrl)
    x0, est0, theta = _start(ctrl, dtype)

    n_samples = int(np.floor(t_end / m.h * (1 + 1e-12)))
    times = np.zeros(n_samples * S + 1, dtype=dtype)
    lib.smp_times(len(times), times)
    times = times.astype(np.float64)
    # r and D^alpha r at the samples t = k h (what each step gets); d at every plant node
    refs = np.ascontiguousarray(np.column_stack(reference_values(ref, times[::S])), dtype=dtype)
    d_all = dist(times)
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
    kept = [0]
    chunk = max(1, 4000 // S)
    buf = np.zeros((chunk * S, width), dtype=dtype) if samples_only else None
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
        if samples_only:
            idx = list(range(S - 1, got, S))
            if got < want * S and (not idx or idx[-1] != got - 1):
                idx.append(got - 1)
            log[rows:rows + len(idx)] = buf[idx]
            kept += [done + i for i in idx]
            rows += len(idx)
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
    log = log[:rows].astype(np.float64)
    keep = np.array(kept) if samples_only else np.arange(done)
    times = times[keep]
    if not np.array_equal(log[:, 0], times):
        raise FogenError("internal: the sampled driver's node times differ from smp_times()")
    if on_target:               # r at the logged nodes; dr: what each sample's step got, held until the next
        r_log, dr_log = np.asarray(ref.value(times), dtype=np.float64), refs[:, 1].astype(np.float64)[keep // S]
    else:                       # exact at the logged nodes (the samples' values again when only they are logged)
        r_log, dr_log = reference_values(ref, times)
    inputs = np.column_stack([r_log, dr_log, d_all[keep]])
    u, x, est = log[:, 1], log[:, 2:2 + n], log[:, 2 + n:2 + n + m.n_est]
    plant = code.manifest.schemes[[s.instance for s in code.manifest.schemes].index("plant")]
    res = _result(ctrl, code, times, x, u, inputs, est, stopped, wall, ref, [], "sampled", S,
                  f"{m.name}_step every h = {m.h:g} (zero-order hold); plant: fixed-memory product-trapezoidal "
                  f"PECE, step h / {S} = {plant.h:g}, plain start, {plant.modes} modes", gains,
                  errors=_errors(code, x, inputs[:, 0], inputs[:, 1], est, n, gains))
    res.status = log[:, -1].astype(int)
    res.logged = "samples" if samples_only else "nodes"
    res.noise, res.sensor = None if noise is None else noise.astype(np.float64), sensor.describe(m.simulation)
    if on_target:
        res.dr_method = (f"D^alpha r: on-target, {m.name}_ref_step from the samples of r (fixed-memory L1, "
                         f"window {code.manifest.sizes['REF_WINDOW']}, {code.manifest.sizes['REF_MODES']} modes), "
                         "held between samples")
    stride = 1 if samples_only else S
    at_samples, sample_t = res.status[::stride], times[::stride]
    for name, value in code.manifest.status.items():
        hits = np.flatnonzero(at_samples == value)
        if name == "OK" or not hits.size:
            continue
        if refused(name):
            res.step_errors[name] = (int(hits.size), float(sample_t[hits[0]]))
        meaning = status_codes(gains=True, guard=True).get(name, (value, "unknown status"))[1]
        res.notes.append(f"{m.name}_step returned {name} at {hits.size} samples from t = {sample_t[hits[0]]:.6g} "
                         f"({meaning})")
    return res


def _errors(code: EmittedCode, x, r, dr, est, n: int, gains: np.ndarray | None = None):
    """z_i and alpha_i of every row, through the `errors` graph (CasADi map)."""
    graph = run_graph(code, "errors")
    fn = graph.function
    rows = x.shape[0]
    extra = [np.tile(np.asarray(gains, dtype=float)[:, None], (1, rows))] if "gains" in graph.inputs else []
    out = _mapped(fn, rows)(x.T, r[None, :], dr[None, :], est.T, *extra)
    out = out if isinstance(out, (list, tuple)) else [out]
    zs = np.array(out[0]).T
    alphas = np.array(out[1]).T if n > 1 else np.zeros((rows, 0))
    return zs, alphas

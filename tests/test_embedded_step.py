"""Embedded-grade C, whole emitted file: expression functions + integrators +
controller step (<name>_init/<name>_step) + simulation driver (<name>_sim_*).

1. warning-clean under gcc, clang, g++ (as C++) and arm-none-eabi-gcc with the
   strict warning set, both precisions, for the paper examples and a spec
   with g = x1; memory rules on the whole object (no heap, VLA, recursion,
   mutable statics; memcpy/memset from gcc's lowering allowed); sizeof(<name>_ctrl)
   is a compile-time constant (a file-scope array of that size builds under
   -Wvla -Werror) and matches <name>_ctrl_size() and the size report;
2. float: the Cortex-M4F object of the whole float file has no soft-double
   helper; the cost of float (history in float too) is measured on the
   closed loop (sim driver, t <= 10 s) and on the controller step replaying a
   recorded trace;
3. target = host: <name>_step replays a 500-sample closed-loop trace on QEMU
   mps2-an386 and on the host, same C, same hex-exact inputs; the step is
   compared with the sim driver's u at the same instants (reported, not equal);
4. soak: 10^7 steps under ASan + UBSan, no sanitizer report, no NaN/Inf, no
   growth of the process's own (anonymous) resident memory: benchmarks/soak.py,
   run by `make soak` after `make test` in CI (tests/test_scripts_smoke.py runs
   its 10^4-step --smoke);
5. bad runtime input on the target as on the host: non-finite input ->
   <NAME>_ERR_INPUT, |g(x)| < <NAME>_G_MIN -> <NAME>_ERR_GAIN, u = last valid u,
   never NaN;
6. the report's ops per step (2 x control_law + integrator) against an
   operation-counting C++ build of the same file.

Tests marked ``target`` need arm-none-eabi-gcc and qemu-system-arm; they skip
without them unless FOGEN_REQUIRE_TARGET=1 (see test_target.py).
"""

from __future__ import annotations

import inspect
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from support import qemu as target
from support.helpers import COMPILERS, EXAMPLES, ROOT, make_spec, memory_violations, nm_symbols, parallel, require_toolchain, run
from fogen.codegen.binding import bind
from fogen.toolchain.cbuild import compile_shared, load
from fogen.design.derive import derive
from fogen.codegen.emit import emit
from fogen.design.model import build_model
from fogen.fractional.caputo import reference_signal, signal_function
from fogen.checks.report import build_report, format_report, public_functions
from fogen.simulation.simulate import node_times, simulate
from fogen.frontend.spec import load_spec
from fogen.core.symbols import states


PRECISIONS = ("double", "float")
JOBS = max(2, os.cpu_count() or 2)
PAPER = ("paper_second_order", "paper_second_order_tracking", "chua_hartley")
TRACE = ("paper_second_order_tracking", "chua_hartley")
N_TRACE = 500








# --------------------------------------------------------------------------
# the controllers under test


def _gain_spec():
    """g = x1: the step must refuse |x1| < G_MIN."""
    x1, x2 = states(2)
    return make_spec([[x1 ** 2], [x1 * x2]], g=x1, name="gainx1", alpha=sp.Rational(7, 10))


@pytest.fixture(scope="module")
def specs():
    out = {name: load_spec(EXAMPLES / f"{name}.yaml") for name in PAPER}
    out["gainx1"] = _gain_spec()
    return out


@pytest.fixture(scope="module")
def controllers(specs):
    return {k: derive(build_model(s)) for k, s in specs.items()}


@pytest.fixture(scope="module")
def emitted(controllers, tmp_path_factory):
    """(spec, precision) -> (directory holding <name>.c/.h, EmittedCode)."""
    root = tmp_path_factory.mktemp("emitted")

    def one(item):
        key, prec = item
        code = emit(controllers[key], prec)
        d = root / f"{key}-{prec}"
        d.mkdir()
        for fname, text in code.files.items():
            (d / fname).write_text(text)
        return item, (d, code)

    # sequential: emission is Python/CasADi work (~1.5 s for all eight), threads gain nothing
    return dict(one(item) for item in [(k, p) for k in controllers for p in PRECISIONS])


def _whole_file(code) -> str:
    return code.files[f"{code.name}.c"]


# --------------------------------------------------------------------------
# 1. the whole file: warnings, memory, constant-size state


def test_emitted_file_has_every_part(emitted):
    """The checks below look at the whole file: expressions, integrator, step, both sim drivers."""
    for (key, prec), (_, code) in emitted.items():
        names = set(public_functions(code))
        for part in ("control_law", "input_gain", "plant_rhs", "init", "step", "ctrl_size", "estimates",
                     "sim_init", "sim_step", "smp_init", "smp_run"):
            assert part in names, (key, prec, part)
        text = _whole_file(code)
        for static in ("fi_commit", "fi_predict", "fi_correct", "fi_init"):
            assert f"static void {code.name}_{static}(" in text, (key, prec, static)


def _need(tool: str) -> None:
    if tool == target.CROSS_CC:
        require_toolchain()
    elif shutil.which(tool) is None:
        pytest.skip(f"{tool} not installed")


@pytest.mark.parametrize("compiler", [
    "gcc", "clang", "g++", pytest.param("arm-none-eabi-gcc", marks=pytest.mark.target)])
def test_whole_file_warning_clean(compiler, emitted, tmp_path):
    flags = COMPILERS[compiler]
    _need(flags[0])

    def one(item):
        (key, prec), (d, code) = item
        p = run([*flags, "-c", d / f"{code.name}.c", "-o", tmp_path / f"{key}-{prec}.o"])
        return (key, prec), p.returncode, (p.stdout + p.stderr).strip()

    results = parallel(one, sorted(emitted.items()))
    assert len(results) == 2 * (len(PAPER) + 1)
    bad = [f"--- {k} {p}: exit {rc}\n{out}" for (k, p), rc, out in results if rc or out]
    assert not bad, " ".join(flags) + "\n" + "\n".join(bad)


PROBE = """#include "{name}.h"
/* file-scope arrays: only legal when the sizes are integer constant expressions */
char {name}_probe_ctrl[sizeof({name}_ctrl)];
char {name}_probe_sim[sizeof({name}_sim)];
char {name}_probe_smp[sizeof({name}_smp)];
"""


def _probe_sizes(d: Path, code, cc_flags, nm: str, out: Path) -> dict[str, int]:
    src = out / f"probe-{code.name}-{code.precision}.c"
    obj = src.with_suffix(".o")
    src.write_text(PROBE.format(name=code.name))
    p = run([*cc_flags, "-Wvla", "-fno-common", f"-I{d}", "-c", src, "-o", obj])
    assert p.returncode == 0 and not p.stderr.strip(), p.stdout + p.stderr
    sizes = {}
    for line in run([nm, "-S", obj]).stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3].startswith(f"{code.name}_probe_"):
            sizes[parts[3].rsplit("_", 1)[1]] = int(parts[1], 16)
    return sizes


def _min_ctrl_bytes(code) -> int:
    """The integrator history alone, plus est, est_pred, u and work (no padding)."""
    s, real = code.sizes, 8 if code.precision == "double" else 4
    return real * (s["NEST"] * s["CTRL_FI_HIST_PER_STATE"] + 2 * s["NEST"] + 1 + s["WORK_SIZE"])


@pytest.mark.parametrize("where", ["host", pytest.param("cm4", marks=pytest.mark.target)])
def test_state_size_is_a_compile_time_constant(where, emitted, tmp_path):
    if where == "cm4":
        require_toolchain()
        flags, nm = COMPILERS["arm-none-eabi-gcc"], target.CROSS_NM
    else:
        flags, nm = COMPILERS["gcc"], "nm"
    for (key, prec), (d, code) in sorted(emitted.items()):
        sizes = _probe_sizes(d, code, flags, nm, tmp_path)
        assert set(sizes) == {"ctrl", "sim", "smp"}, (key, prec, sizes)
        assert sizes["ctrl"] >= _min_ctrl_bytes(code), (key, prec, sizes)
        assert sizes["smp"] >= sizes["ctrl"], (key, prec, sizes)
        if where == "host" and prec == "double":
            lib = bind(load(compile_shared(code.files, f"{code.name}.c")), code.manifest)
            for kind in ("ctrl", "sim", "smp"):
                assert getattr(lib, f"{kind}_size")() == sizes[kind], (key, kind)
    # and the probe can fail: a size that is not constant
    bad = tmp_path / "vla.c"
    bad.write_text("extern int n_runtime;\nvoid f(void);\nvoid f(void) { char a[n_runtime]; a[0] = 0; (void)a; }\n")
    p = run([*flags, "-Wvla", "-c", bad, "-o", tmp_path / "vla.o"])
    assert p.returncode != 0 and "variable length array" in p.stderr


def _objects(emitted, out: Path, flags, nm):
    flags = [*flags, "-Wvla", "-fstack-usage", "-fcallgraph-info=su"]

    def one(item):
        (key, prec), (d, code) = item
        obj = out / f"{key}-{prec}.o"
        p = run([*flags, "-c", d / f"{code.name}.c", "-o", obj])
        assert p.returncode == 0 and not p.stderr.strip(), p.stdout + p.stderr
        return (key, prec), (obj, code)

    return dict(parallel(one, sorted(emitted.items())))


def _check_whole_object(objects, nm: str, size_tool: str):
    bad = {}
    for (key, prec), (obj, code) in sorted(objects.items()):
        fns = [f"{code.name}_{f}" for f in public_functions(code)]
        assert f"{code.name}_step" in fns and f"{code.name}_sim_step" in fns
        # the manifest names every function the object exports
        exported = {n for t, n in nm_symbols(nm, obj, "--defined-only") if t == "T"}
        assert exported == set(fns), (key, prec, sorted(exported ^ set(fns)))
        if v := memory_violations(obj, code.name, nm, fns):
            bad[(key, prec)] = v
        text, data, bss = run([size_tool, "-B", "-d", obj]).stdout.splitlines()[1].split()[:3]
        assert int(text) > 0 and int(data) == 0 and int(bss) == 0, (key, prec, text, data, bss)
    assert not bad, bad


def test_whole_object_memory_host(emitted, tmp_path):
    _check_whole_object(_objects(emitted, tmp_path, COMPILERS["gcc"], "nm"), "nm", "size")


@pytest.fixture(scope="module")
def cm4_objects(emitted, tmp_path_factory):
    require_toolchain()
    return _objects(emitted, tmp_path_factory.mktemp("cm4"), COMPILERS["arm-none-eabi-gcc"], target.CROSS_NM)


@pytest.mark.target
def test_whole_object_memory_cm4(cm4_objects):
    _check_whole_object(cm4_objects, target.CROSS_NM, target.CROSS_SIZE)


@pytest.mark.target
def test_cm4_float_whole_file_has_no_double_helpers(cm4_objects, emitted, tmp_path):
    for (key, prec), (obj, _) in sorted(cm4_objects.items()):
        helpers = target.undefined_double_helpers(obj)
        if prec == "float":
            assert helpers == [], (key, helpers)
        else:
            assert {"__aeabi_dmul", "__aeabi_dadd"} <= set(helpers), (key, helpers)
    # the same through the CLI: `fogen build --precision float`
    from fogen.cli import main

    out = tmp_path / "cli"
    assert main(["build", str(EXAMPLES / "paper_second_order.yaml"), "-o", str(out), "--precision", "float"]) == 0
    code = emitted[("paper_second_order", "float")][1]
    assert (out / "paper_second_order.c").read_text() == _whole_file(code)
    obj = target.compile_object(out / "paper_second_order.c", tmp_path / "cli.o",
                                extra_cflags=["-Werror", "-Wdouble-promotion", "-Wconversion"])
    assert target.undefined_double_helpers(obj) == []


# --------------------------------------------------------------------------
# 2. float vs double on the closed loop (the sim driver)


def sim_run(ctrl, code, t_end: float, x0=None) -> tuple[np.ndarray, np.ndarray]:
    """The C sim driver over [0, t_end] in the precision of `code`, one
    <name>_sim_step per node (fogen.simulation.simulate.simulate batches the same steps in
    <name>_sim_run); here every node time is checked and x0 can be perturbed.
    Returns the node times and rows [u, x, est]. Inputs r, D^alpha r, d are
    evaluated in double at the exact node times."""
    m = ctrl.model
    n, ne = m.n, m.n_est
    lib = bind(load(compile_shared(code.files, f"{m.name}.c")), code.manifest)
    dtype = lib.dtype
    mem = lib.struct("sim")
    sim = m.simulation
    ref, dist = reference_signal(sim.r, m.alpha), signal_function(sim.d)
    times = node_times(code, t_end, lib)
    r, dr, d = ref.value(times), ref.caputo(times), dist(times)
    x0 = np.array([float(v) for v in (sim.x0 if x0 is None else x0)], dtype=dtype)
    est0 = np.array([float(v) for v in sim.est0], dtype=dtype)
    theta = np.array([float(v) for v in sim.theta], dtype=dtype)
    assert lib.sim_init(mem, x0, est0, theta, r[0], dr[0], d[0], 1) == 0
    out = np.zeros((len(times), 1 + n + ne))
    buf = np.zeros(1 + n + ne, dtype=dtype)
    lib.sim_read(mem, buf)
    out[0] = buf
    for k in range(1, len(times)):
        t = float(lib.sim_next_time(mem))
        assert abs(t - times[k]) <= 1e-6 * max(1.0, times[k]), (k, t, times[k])
        assert lib.sim_step(mem, r[k], dr[k], d[k]) == 0, k
        lib.sim_read(mem, buf)
        out[k] = buf
    return times, out


# Measured (gcc 12.2, glibc, x86-64) for examples/paper_second_order.yaml, t <= 10 s,
# float build (history float too) vs double build, both through the C sim driver
# (integrator with shifted modes and four-lane mode sums, docs/integrator.md#shifted-modes):
#   t <= 3 s (before chattering): max |du| 8.6e-4 (max |u| 18.2), max |dest| 8.3e-4
#   t <= 10 s:                    max |du| 27.9, max |dest| 0.14 (D_hat; rel. to max|est| 1e-2)
# From t ~ 4.3 s on the loop chatters at the sampling rate (sg(z) = z/hypot(z, eps), eps = e^-t
# small, D_hat sg(z_2) switching every few samples; irregular, autocorrelation -0.5 at lag 2):
# there the pointwise u of any two runs differs by O(|u|). A 1-ulp change of x1(0) in the
# double build gives the same: max |du| 28 over t <= 10 s (1.1e-12 for t <= 3 s). So the
# late u deviation is the loop's sensitivity, not a float defect; the estimates stay close.
SIM_T_CALM = 3.0
SIM_FLOAT_DU_CALM = 6e-3        # measured 8.6e-4
SIM_FLOAT_DEST_CALM = 1e-2      # measured 8.3e-4
SIM_FLOAT_DEST_ALL = 0.5        # measured 0.14
# chua_hartley (no chattering): max |du| 0.46 at t = 9.6 s (max |u| 54.9), 2.1e-3 for t <= 7 s:
# where z_3 crosses 0 with eps(t) ~ 1e-4 the slope 1/eps of sg amplifies the float rounding of
# z_3; max |dest| 5.3e-4. A 1-ulp change of x1(0): |du| 3.6e-12 for t <= 7 s, and the same sg
# spike at 9.6 s lifts it to 1.8e-6 (3e-8 of max |u|; 8e-7 with the previous integrator's
# rounding order: the spike amplifies whatever rounding is there, ~1e6).
SIM_CHUA_FLOAT_DU = 5.0         # measured 0.46
SIM_CHUA_FLOAT_DEST = 5e-3      # measured 5.3e-4
SIM_CHUA_SMOOTH = 7.0           # before the sg spike
SIM_CHUA_ULP_SMOOTH = 1e-9      # measured 3.6e-12
SIM_CHUA_ULP_REL = 1e-6         # 1-ulp |du| / max |u| over t <= 10 s, measured 3.2e-8


# emit(..., history="double"): a float build that keeps the integrator history in double
# (soft-double on the Cortex-M4F). Measured next to the all-float build: paper_second_order
# t <= 3 s |du| 4.3e-6, |dest| 7.3e-7 (all-float: 6.0e-4, 8.4e-4); chua_hartley t <= 10 s
# |dest| 3.0e-5 (5.1e-4), |du| 0.37 (0.48: the sg spikes stay, they come from z in float).
HAS_HISTORY = "history" in inspect.signature(emit).parameters


@pytest.fixture(scope="module")
def closed_loops(controllers, specs):
    """(spec, variant) -> (times, rows [u, x, est]) over t <= 10 s."""
    jobs = []
    for key in ("paper_second_order", "chua_hartley"):
        sim = specs[key].simulation
        jobs += [(key, "double", None), (key, "float", None)]
        if HAS_HISTORY:
            jobs.append((key, "float/history-double", None))
        x0 = list(sim.x0)
        x0[0] = sp.Rational(float(np.nextafter(float(x0[0]), 2.0)))
        jobs.append((key, "double+1ulp", x0))

    def one(job):
        key, variant, x0 = job
        ctrl = controllers[key]
        if variant == "float/history-double":
            code = emit(ctrl, "float", history="double")
        else:
            code = emit(ctrl, variant.split("+")[0])
        return (key, variant), sim_run(ctrl, code, 10.0, x0)

    return dict(parallel(one, jobs))


def _devs(rows_a, rows_b, n, mask):
    du = float(np.max(np.abs(rows_a[mask, 0] - rows_b[mask, 0])))
    dx = float(np.max(np.abs(rows_a[mask, 1:1 + n] - rows_b[mask, 1:1 + n])))
    dest = float(np.max(np.abs(rows_a[mask, 1 + n:] - rows_b[mask, 1 + n:])))
    return du, dx, dest


def test_float_closed_loop_vs_double(closed_loops, controllers):
    lines = []
    for key in ("paper_second_order", "chua_hartley"):
        n = controllers[key].model.n
        t, d = closed_loops[(key, "double")]
        _, f = closed_loops[(key, "float")]
        _, p = closed_loops[(key, "double+1ulp")]
        for rows in (d, f, p):
            assert np.all(np.isfinite(rows))
        calm, every = t <= SIM_T_CALM, t <= 10.0
        fc, fa, pc, pa = (_devs(f, d, n, calm), _devs(f, d, n, every), _devs(p, d, n, calm), _devs(p, d, n, every))
        lines.append(f"{key}: float vs double, t <= {SIM_T_CALM:g} s: |du| {fc[0]:.3g} |dx| {fc[1]:.3g} "
                     f"|dest| {fc[2]:.3g}; t <= 10 s: |du| {fa[0]:.3g} |dx| {fa[1]:.3g} |dest| {fa[2]:.3g} "
                     f"(max |u| {np.max(np.abs(d[:, 0])):.3g}, max |est| {np.max(np.abs(d[:, 1 + n:])):.3g})")
        if HAS_HISTORY:
            _, hd = closed_loops[(key, "float/history-double")]
            hc, ha = _devs(hd, d, n, calm), _devs(hd, d, n, every)
            lines.append(f"{key}: float with double history vs double, t <= {SIM_T_CALM:g} s: |du| {hc[0]:.3g} "
                         f"|dest| {hc[2]:.3g}; t <= 10 s: |du| {ha[0]:.3g} |dest| {ha[2]:.3g}")
            assert hc[2] <= fc[2] and ha[2] <= 2 * fa[2] + 1e-12, (hc, fc, ha, fa)
        lines.append(f"{key}: double, x1(0) + 1 ulp: t <= {SIM_T_CALM:g} s |du| {pc[0]:.3g}; "
                     f"t <= 10 s |du| {pa[0]:.3g} |dest| {pa[2]:.3g}")
        if key == "paper_second_order":
            assert fc[0] <= SIM_FLOAT_DU_CALM and fc[2] <= SIM_FLOAT_DEST_CALM, fc
            assert fa[2] <= SIM_FLOAT_DEST_ALL, fa
            assert pc[0] <= 1e-9                 # the loop is smooth before the chattering ...
            assert pa[0] >= 0.1 * fa[0]          # ... and after it 1 ulp does what float does
        else:
            assert fa[0] <= SIM_CHUA_FLOAT_DU and fa[2] <= SIM_CHUA_FLOAT_DEST, fa
            smooth = _devs(p, d, n, t <= SIM_CHUA_SMOOTH)
            assert smooth[0] <= SIM_CHUA_ULP_SMOOTH, smooth                     # a smooth loop ...
            assert pa[0] <= SIM_CHUA_ULP_REL * np.max(np.abs(d[:, 0])), pa       # ... up to the sg spike
    print("\n" + "\n".join(lines))


# --------------------------------------------------------------------------
# 3. the recorded trace, replayed by <name>_step on the host and on QEMU


def record_trace(ctrl, code, n: int = N_TRACE) -> dict[str, np.ndarray]:
    """(t_k, x_k, r_k, dr_k) at t_k = k h, k < n, from the double sim driver
    (fogen.simulation.simulate.simulate). The graded start-up puts no node at k h for
    0 < k < NB (= 4 here): x is interpolated linearly between the (dense)
    substep nodes there; every other x_k is a node value. u_sim: the sim's u at
    the same instants (NaN where there is no node)."""
    m = ctrl.model
    h = float(m.h)
    res = simulate(ctrl, code, t_end=(n - 1) * h, progress=False)
    assert res.stopped is None
    tn = res.t
    tk = np.arange(n) * h
    idx = np.searchsorted(tn, tk)
    idx = np.minimum(idx, len(tn) - 1)
    on_node = np.abs(tn[idx] - tk) <= 1e-12 * np.maximum(1.0, tk)
    x = np.column_stack([np.interp(tk, tn, res.column(f"x{i}")) for i in range(1, m.n + 1)])
    x[on_node] = np.column_stack([res.column(f"x{i}") for i in range(1, m.n + 1)])[idx[on_node]]
    ref = reference_signal(m.simulation.r, m.alpha)
    est0 = np.array([float(v) for v in m.simulation.est0])
    u_sim = np.where(on_node, res.column("u")[idx], np.nan)
    est_sim = np.array([res.column(e)[idx[-1]] for e in res.est_names])
    return {"t": tk, "x": x, "r": np.asarray(ref.value(tk), float), "dr": np.asarray(ref.caputo(tk), float),
            "est0": est0, "u_sim": u_sim, "est_sim": est_sim, "on_node": on_node}


MEASURE = r"""
#ifdef FGT_BARE_METAL
/* Stack of one call, callees (libm, soft-double helpers) included: paint
 * PAINT_BYTES below SP, call, find the deepest overwritten word. */
#define PAINT 0xC0FFEE11u
#define PAINT_BYTES 4096u
static inline uintptr_t current_sp(void) {
    uintptr_t sp;
    __asm__ volatile ("mov %0, sp" : "=r"(sp));
    return sp;
}
#define MEASURE(max, call) do { \
    const uintptr_t sp_ = current_sp(); \
    volatile uint32_t *lo_ = (volatile uint32_t *)(sp_ - PAINT_BYTES); \
    volatile uint32_t *p_; \
    for (p_ = lo_; (uintptr_t)p_ < sp_; ++p_) *p_ = PAINT; \
    call; \
    p_ = lo_; \
    while ((uintptr_t)p_ < sp_ && *p_ == PAINT) ++p_; \
    if ((uint32_t)(sp_ - (uintptr_t)p_) > (max)) (max) = (uint32_t)(sp_ - (uintptr_t)p_); \
} while (0)
#else
#define MEASURE(max, call) do { (void)(max); call; } while (0)
#endif
"""

REPLAY = r"""/* {name}: replay a recorded closed-loop trace through {name}_step. */
#include <stdint.h>
#include "fogen_target.h"
#include "{name}.h"

#define NS {n}
static const {name}_real T[NS] = {{ {t} }};
static const {name}_real X[NS][{NAME}_NX] = {{ {x} }};
static const {name}_real R[NS] = {{ {r} }};
static const {name}_real DR[NS] = {{ {dr} }};
static const {name}_real EST0[{NAME}_NEST] = {{ {est0} }};
static {name}_ctrl ctrl;
{measure}
int main(void) {{
    {name}_real u = 0;
    char label[32];
    uint32_t stack_init = 0, stack_step = 0;
    int st = -1, k, nbad = 0;
    MEASURE(stack_init, st = {name}_init(&ctrl, {NAME}_H, EST0));
    if (st != {NAME}_OK) {{
        return 3;
    }}
    for (k = 0; k < NS; ++k) {{
        MEASURE(stack_step, st = {name}_step(&ctrl, T[k], X[k], R[k], DR[k], &u));
        if (st != {NAME}_OK) {{
            ++nbad;
        }}
        snprintf(label, sizeof label, "u.%d", k);
        {print}(label, u);
    }}
    for (k = 0; k < {NAME}_NEST; ++k) {{
        snprintf(label, sizeof label, "est.%d", k);
        {print}(label, ctrl.est[k]);
    }}
    fgt_print_int("nbad", (long)nbad);
    fgt_print_int("steps", (long)ctrl.steps);
    fgt_print_int("ctrl_size", (long){name}_ctrl_size());
    fgt_print_int("stack.init", (long)stack_init);
    fgt_print_int("stack.step", (long)stack_step);
    return 0;
}}
"""


def c_literal(v: float, precision: str) -> str:
    """Hex-exact C literal of v in `precision` (float: v rounded to float32 first)."""
    if precision == "float":
        return float(np.float32(v)).hex() + "f"
    return float(v).hex()


def replay_source(code, trace) -> str:
    prec = code.precision

    def row(vals):
        return ", ".join(c_literal(v, prec) for v in vals)

    return REPLAY.format(
        name=code.name, NAME=code.name.upper(), n=len(trace["t"]), measure=MEASURE,
        t=row(trace["t"]), r=row(trace["r"]), dr=row(trace["dr"]), est0=row(trace["est0"]),
        x=", ".join("{" + row(v) + "}" for v in trace["x"]),
        print="fgt_print_f64" if prec == "double" else "fgt_print_f32")


# the target build of the harness program and the emitted file: strict as on the host
TARGET_EXTRA = ["-Werror", "-Wdouble-promotion", "-Wconversion", "-Wshadow"]


def _build_and_run(src: Path, d: Path, code, w: Path, on_target: bool):
    if on_target:
        elf = target.cross_compile([src, d / f"{code.name}.c"], [d], w / "app.elf", extra_cflags=TARGET_EXTRA)
        res = target.run_qemu(elf, timeout=60)
        frames = target.stack_usage(target.build_dir_for(elf))
    else:
        exe = target.host_compile([src, d / f"{code.name}.c"], [d], w / "app_host", extra_cflags=["-Werror"])
        res = target.run_host(exe, timeout=60)
        frames = {}
    assert res.exit_status == 0, (src, on_target, res.stdout[-2000:], res.stderr)
    return target.parse_values(res.stdout), frames


@pytest.fixture(scope="module")
def traces(controllers, emitted, specs):
    return {key: record_trace(controllers[key], emitted[(key, "double")][1])
            for key in TRACE}


def _replays(traces, emitted, root, on_target: bool) -> dict:
    """(spec, precision) -> what _build_and_run gives for the replay of its trace."""

    def one(item):
        key, prec = item
        d, code = emitted[(key, prec)]
        w = root / f"{key}-{prec}"
        w.mkdir()
        src = w / "replay.c"
        src.write_text(replay_source(code, traces[key]))
        return item, _build_and_run(src, d, code, w, on_target=on_target)

    return dict(parallel(one, [(k, p) for k in TRACE for p in PRECISIONS]))


@pytest.fixture(scope="module")
def host_replays(traces, emitted, tmp_path_factory):
    """(spec, precision) -> FGT values of the host replay."""
    replays = _replays(traces, emitted, tmp_path_factory.mktemp("replay-host"), on_target=False)
    return {item: result[0] for item, result in replays.items()}


@pytest.fixture(scope="module")
def target_replays(traces, emitted, tmp_path_factory):
    """(spec, precision) -> (FGT values of the QEMU replay, .su frames)."""
    require_toolchain()
    return _replays(traces, emitted, tmp_path_factory.mktemp("replay-target"), on_target=True)


def _replay_arrays(values, nest: int):
    u = np.array([values[f"u.{k}"].value for k in range(N_TRACE)])
    est = np.array([values[f"est.{j}"].value for j in range(nest)])
    return u, est


def norm_dev(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b| (normwise over the whole trace)."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# Target (arm-none-eabi-gcc 12.2.1 -Os + newlib-nano libm, QEMU) vs host (gcc 12.2 -O2 + glibc),
# same C, same trace, normwise max |a - b| / max |b| over the 500 u and over the final estimates.
# Measured: double  paper_second_order_tracking u 9.1e-16, est 7.7e-16 (75/505 values bit-identical:
#                   a few-ulp libm difference in exp/hypot enters the estimates and every later u;
#                   elementwise max 6.7e-13 = 4096 ulp, on a u near a zero crossing);
#                   chua_hartley u 6.5e-17, est 1.6e-17 (501/509 bit-identical, max 4 ulp)
#           float   paper_second_order_tracking u 1.4e-7, est 0 (450/505 bit-identical);
#                   chua_hartley u 8.7e-9, est 0 (507/509 bit-identical)
DOUBLE_TARGET_HOST = 1e-12        # the brief's bound
FLOAT_TARGET_HOST = 2e-6          # ~14x the measured 1.4e-7
# Float step vs double step, both on the host, same trace (rounded to float for the float build):
# measured u 7.8e-5 / 3.0e-4 normwise (max |du| 2.1e-3 / 1.6e-2), final est 6.2e-5 / 6.4e-4
# for paper_second_order_tracking / chua_hartley.
FLOAT_STEP_VS_DOUBLE = 5e-3


@pytest.mark.target
def test_step_on_target_matches_host(target_replays, host_replays, emitted, traces):
    lines = []
    for (key, prec), (tv, frames) in sorted(target_replays.items()):
        hv = host_replays[(key, prec)]
        code = emitted[(key, prec)][1]
        nest = code.sizes["NEST"]
        assert tv["nbad"].value == 0 and hv["nbad"].value == 0
        assert tv["steps"].value == hv["steps"].value == N_TRACE
        ut, et = _replay_arrays(tv, nest)
        uh, eh = _replay_arrays(hv, nest)
        assert np.all(np.isfinite(ut)) and np.all(np.isfinite(et))
        du, de = norm_dev(ut, uh), norm_dev(et, eh)
        both = np.concatenate([ut, et]), np.concatenate([uh, eh])
        elem = float(np.max(np.abs(both[0] - both[1]) / np.maximum(np.abs(both[1]), 1e-300)))
        keys = [k for k in tv if k.startswith(("u.", "est."))]
        ulps = max(target.ulp_distance(tv[k], hv[k]) for k in keys)
        same = sum(tv[k].bits == hv[k].bits for k in keys)
        lines.append(f"{key} {prec}: target vs host u {du:.3g}, est {de:.3g} (normwise), elementwise {elem:.3g}, "
                     f"max {ulps} ulp, "
                     f"{same}/{len(keys)} bit-identical; stack incl. libm/libgcc: init {tv['stack.init'].value} B, "
                     f"step {tv['stack.step'].value} B (own frame {frames[f'{code.name}_step']} B); "
                     f"sizeof ctrl {tv['ctrl_size'].value} B")
        bound = DOUBLE_TARGET_HOST if prec == "double" else FLOAT_TARGET_HOST
        assert du <= bound and de <= bound, (key, prec, du, de)
        assert frames[f"{code.name}_step"] <= tv["stack.step"].value < 4096
        assert frames[f"{code.name}_init"] <= tv["stack.init"].value < 4096
    print("\n" + "\n".join(lines))


def test_float_step_vs_double_step(host_replays, emitted):
    lines = []
    for key in TRACE:
        nest = emitted[(key, "double")][1].sizes["NEST"]
        uf, ef = _replay_arrays(host_replays[(key, "float")], nest)
        ud, ed = _replay_arrays(host_replays[(key, "double")], nest)
        du, de = norm_dev(uf, ud), norm_dev(ef, ed)
        lines.append(f"{key}: float step vs double step over {N_TRACE} samples: u {du:.3g} normwise "
                     f"(max |du| {np.max(np.abs(uf - ud)):.3g}), final est {de:.3g} normwise")
        assert du <= FLOAT_STEP_VS_DOUBLE and de <= FLOAT_STEP_VS_DOUBLE, (key, du, de)
    print("\n" + "\n".join(lines))


def test_step_vs_sim_driver(host_replays, traces, emitted):
    """step() sees only the samples and corrects the estimates with the measured x;
    the sim integrates plant and controller jointly with graded start-up: the two u
    agree to the discretisation error, not to rounding. Measured, not asserted equal."""
    lines = []
    for key in TRACE:
        tr = traces[key]
        nest = emitted[(key, "double")][1].sizes["NEST"]
        u_step, est_step = _replay_arrays(host_replays[(key, "double")], nest)
        m = tr["on_node"]
        diff = np.abs(u_step[m] - tr["u_sim"][m])
        k_max = int(np.flatnonzero(m)[np.argmax(diff)])
        late = m & (tr["t"] >= 1.0)
        lines.append(
            f"{key}: host step vs sim driver u at {int(m.sum())} common instants: max |du| {diff.max():.3g} "
            f"at t = {tr['t'][k_max]:.2f} s (normwise {diff.max() / np.max(np.abs(tr['u_sim'][m])):.3g}); "
            f"t >= 1 s: {np.max(np.abs(u_step[late] - tr['u_sim'][late])):.3g}; "
            f"final est normwise {norm_dev(est_step, tr['est_sim']):.3g}")
        assert np.all(np.isfinite(u_step))
        assert abs(u_step[0] - tr["u_sim"][0]) <= 1e-9 * max(1.0, abs(tr["u_sim"][0]))   # sample 0: same est0
    print("\n" + "\n".join(lines))


# --------------------------------------------------------------------------
# 5. bad runtime input, on the target as on the host

BAD = r"""/* {name}: bad runtime input to {name}_step. */
#include <math.h>
#include <stdint.h>
#include "fogen_target.h"
#include "{name}.h"

typedef {name}_real real;
typedef struct {{ real t, x1, x2, r, dr; }} sample;
#define H {NAME}_H
#define NANV ((real)NAN)
#define INFV ((real)INFINITY)
#define GMIN {NAME}_G_MIN
static {name}_ctrl ctrl;

int main(void) {{
    const sample cases[] = {{
{cases}
    }};
    const int n = (int)(sizeof cases / sizeof cases[0]);
    const real est0[{NAME}_NEST] = {{ 0 }};
    char label[32];
    real u = (real)-7;
    int k;
    if ({name}_init(&ctrl, H, est0) != {NAME}_OK) {{
        return 3;
    }}
    for (k = 0; k < n; ++k) {{
        const real x[{NAME}_NX] = {{ cases[k].x1, cases[k].x2 }};
        const int st = {name}_step(&ctrl, cases[k].t, x, cases[k].r, cases[k].dr, &u);
        snprintf(label, sizeof label, "st.%d", k);
        fgt_print_int(label, (long)st);
        snprintf(label, sizeof label, "u.%d", k);
        {print}(label, u);
    }}
    for (k = 0; k < {NAME}_NEST; ++k) {{
        snprintf(label, sizeof label, "est.%d", k);
        {print}(label, ctrl.est[k]);
    }}
    fgt_print_int("steps", (long)ctrl.steps);
    return 0;
}}
"""

OK, ERR_INPUT, ERR_GAIN, ERR_NONFINITE = 0, 1, 2, 3
# (t, x1, x2, r, dr) as C expressions, expected status ("ok|nonfinite": either), u: "0" none yet,
# "last" = the u of the last OK step, "new" = finite
BAD_CASES = [
    ("0", "(real)0", "(real)0.1", "(real)0", "(real)0", ERR_GAIN, "0"),        # g = x1 = 0 before any sample
    ("0", "NANV", "(real)0.1", "(real)0", "(real)0", ERR_INPUT, "0"),
    ("0", "(real)0.5", "(real)0.1", "(real)0.2", "(real)0", OK, "new"),
    ("H", "NANV", "(real)0.1", "(real)0.2", "(real)0", ERR_INPUT, "last"),
    ("H", "(real)0.5", "INFV", "(real)0.2", "(real)0", ERR_INPUT, "last"),
    ("H", "(real)0.5", "-INFV", "(real)0.2", "(real)0", ERR_INPUT, "last"),
    ("NANV", "(real)0.5", "(real)0.1", "(real)0.2", "(real)0", ERR_INPUT, "last"),
    ("INFV", "(real)0.5", "(real)0.1", "(real)0.2", "(real)0", ERR_INPUT, "last"),
    ("H", "(real)0.5", "(real)0.1", "INFV", "(real)0", ERR_INPUT, "last"),
    ("H", "(real)0.5", "(real)0.1", "(real)0.2", "NANV", ERR_INPUT, "last"),
    ("H", "(real)0", "(real)0.1", "(real)0.2", "(real)0", ERR_GAIN, "last"),
    ("H", "GMIN * (real)0.5", "(real)0.1", "(real)0.2", "(real)0", ERR_GAIN, "last"),
    ("H", "-GMIN * (real)0.25", "(real)0.1", "(real)0.2", "(real)0", ERR_GAIN, "last"),
    ("H", "(real)0.48", "(real)0.12", "(real)0.2", "(real)0", OK, "new"),     # the refused sample, taken
    ("2 * H", "(real)0.46", "(real)0.13", "(real)0.2", "(real)0", OK, "new"),
    ("3 * H", "BIG", "BIG", "(real)0.2", "(real)0", ERR_NONFINITE, "last"),   # finite input, u overflows
    ("3 * H", "(real)0.45", "(real)0.13", "(real)0.2", "(real)0", OK, "new"),
    ("4 * H", "(real)0.44", "(real)0.14", "NANV", "(real)0", ERR_INPUT, "last"),
    ("4 * H", "(real)0.44", "(real)0.14", "(real)0.2", "(real)0", OK, "new"),
]
BIG = {"double": "(real)1e200", "float": "(real)1e30f"}


def bad_source(code) -> str:
    rows = ",\n".join("        { " + ", ".join(c[:5]) + " }" for c in BAD_CASES)
    return BAD.format(name=code.name, NAME=code.name.upper(),
                      cases=rows.replace("BIG", BIG[code.precision]),
                      print="fgt_print_f64" if code.precision == "double" else "fgt_print_f32")


def _check_bad_run(values, label: str):
    last = None
    for k, (*_, status, u_rule) in enumerate(BAD_CASES):
        st, u = values[f"st.{k}"].value, values[f"u.{k}"]
        assert math.isfinite(u.value), (label, k, u)
        assert st == status, (label, k, st, status)
        if u_rule == "0":
            assert u.value == 0.0, (label, k, u)
        elif u_rule == "last":
            assert u.bits == last.bits, (label, k, u, last)
        else:
            last = u
    nest = sum(1 for v in values if v.startswith("est."))
    assert all(math.isfinite(values[f"est.{j}"].value) for j in range(nest)), label
    assert values["steps"].value == sum(c[5] == OK for c in BAD_CASES)


def _bad_runs(emitted, root: Path, on_target: bool) -> dict:
    def one(prec):
        d, code = emitted[("gainx1", prec)]
        w = root / f"{prec}-{'target' if on_target else 'host'}"
        w.mkdir()
        src = w / "bad.c"
        src.write_text(bad_source(code))
        return prec, _build_and_run(src, d, code, w, on_target)[0]

    return dict(parallel(one, PRECISIONS))


@pytest.fixture(scope="module")
def bad_host_runs(emitted, tmp_path_factory):
    return _bad_runs(emitted, tmp_path_factory.mktemp("bad-host"), on_target=False)


def test_bad_input_host(bad_host_runs):
    for prec, values in bad_host_runs.items():
        _check_bad_run(values, f"host {prec}")


@pytest.mark.target
def test_bad_input_target(bad_host_runs, emitted, tmp_path):
    """The same rules on QEMU, and the same statuses and u as on the host
    (double: <= 1e-12 relative; float: <= FLOAT_TARGET_HOST)."""
    require_toolchain()
    runs = _bad_runs(emitted, tmp_path, on_target=True)
    for prec, tgt in runs.items():
        _check_bad_run(tgt, f"target {prec}")
        host = bad_host_runs[prec]
        assert host.keys() == tgt.keys()
        bound = DOUBLE_TARGET_HOST if prec == "double" else FLOAT_TARGET_HOST
        for k in host:
            if host[k].kind == "int":
                assert host[k].value == tgt[k].value, (prec, k)
            else:
                assert abs(host[k].value - tgt[k].value) <= bound * max(abs(host[k].value), 1e-30), (prec, k)


# --------------------------------------------------------------------------
# 6. ops per step: the report's count against a counting build

COUNTED = r"""// Every floating operation on a Counted increments fgc_ops.
#include <cmath>
extern unsigned long fgc_ops;
struct Counted {
    double v;
    Counted() : v(0) {}
    Counted(double x) : v(x) {}
    Counted(int x) : v(x) {}
    Counted(unsigned int x) : v(static_cast<double>(x)) {}
    Counted(unsigned long x) : v(static_cast<double>(x)) {}
    Counted &operator+=(Counted o) { ++fgc_ops; v += o.v; return *this; }
    Counted &operator-=(Counted o) { ++fgc_ops; v -= o.v; return *this; }
    Counted &operator*=(Counted o) { ++fgc_ops; v *= o.v; return *this; }
    Counted &operator/=(Counted o) { ++fgc_ops; v /= o.v; return *this; }
};
inline Counted operator+(Counted a, Counted b) { ++fgc_ops; return a.v + b.v; }
inline Counted operator-(Counted a, Counted b) { ++fgc_ops; return a.v - b.v; }
inline Counted operator*(Counted a, Counted b) { ++fgc_ops; return a.v * b.v; }
inline Counted operator/(Counted a, Counted b) { ++fgc_ops; return a.v / b.v; }
inline Counted operator-(Counted a) { ++fgc_ops; return -a.v; }
inline bool operator==(Counted a, Counted b) { return a.v == b.v; }
inline bool operator<(Counted a, Counted b) { return a.v < b.v; }
inline bool operator>(Counted a, Counted b) { return a.v > b.v; }
inline bool operator<=(Counted a, Counted b) { return a.v <= b.v; }
inline bool operator>=(Counted a, Counted b) { return a.v >= b.v; }
inline bool isfinite(Counted a) { return std::isfinite(a.v); }
#define FGC_F1(f) inline Counted f(Counted a) { ++fgc_ops; return std::f(a.v); }
#define FGC_F2(f) inline Counted f(Counted a, Counted b) { ++fgc_ops; return std::f(a.v, b.v); }
FGC_F1(exp) FGC_F1(fabs) FGC_F1(sqrt) FGC_F1(sin) FGC_F1(cos) FGC_F1(tan) FGC_F1(tanh) FGC_F1(atan)
FGC_F1(log) FGC_F1(sinh) FGC_F1(cosh) FGC_F1(cbrt) FGC_F1(floor) FGC_F2(fmax) FGC_F2(fmin) FGC_F2(hypot) FGC_F2(pow)
FGC_F2(atan2) FGC_F2(copysign)
"""

COUNT_MAIN = r"""#include <cstdio>
#include "{name}.h"
unsigned long fgc_ops = 0;
static {name}_ctrl c;
int main() {{
    {name}_real est0[{NAME}_NEST], x[{NAME}_NX], u, dest[{NAME}_NEST], w[{NAME}_WORK_SIZE];
    unsigned long before, worst = 0, last = 0;
    for (int j = 0; j < {NAME}_NEST; ++j) est0[j] = 0.01 * j;
    for (int j = 0; j < {NAME}_NX; ++j) x[j] = 0.3 - 0.1 * j;
    fgc_ops = 0;
    {name}_control_law(0.5, x, 0.1, 0.05, est0, &u, dest, w);
    std::printf("control_law %lu\n", fgc_ops);
    if ({name}_init(&c, {NAME}_H, est0) != 0) return 2;
    for (int k = 0; k < 200; ++k) {{
        before = fgc_ops;
        if ({name}_step(&c, 0.01 * k, x, 0.1, 0.05, &u) != 0) return 3;
        last = fgc_ops - before;
        if (last > worst) worst = last;
    }}
    std::printf("step_steady %lu\nstep_worst %lu\n", last, worst);
    return 0;
}}
"""


def test_ops_per_step_counted(controllers, emitted, tmp_path):
    """Report: ops(step) = input_gain + 1 + 2 x control_law + integrator (steady state),
    and no sample costs more; a C++ build with a counting scalar type agrees."""
    if shutil.which("g++") is None:
        pytest.skip("g++ not installed")
    from fogen.checks.report import driver_ops, step_ops

    def one(key):
        d, code = emitted[(key, "double")]
        p, P = code.name, code.name.upper()
        w = tmp_path / key
        w.mkdir()
        (w / "counted.hpp").write_text(COUNTED)
        header = code.files[f"{p}.h"]
        for typedef in (f"typedef double {p}_real;", f"typedef double {p}_hist_real;"):
            header = header.replace(typedef, typedef.replace("double", "Counted"))
        assert f"typedef Counted {p}_real;" in header
        (w / f"{p}.h").write_text(header)
        (w / f"{p}.c").write_text(code.files[f"{p}.c"])
        (w / "main.cpp").write_text(COUNT_MAIN.format(name=p, NAME=P))
        cmd = ["g++", "-std=c++11", "-O1", "-include", w / "counted.hpp", f"-I{w}", "-x", "c++", w / f"{p}.c",
               "-x", "c++", w / "main.cpp", "-o", w / "count"]
        pr = run(cmd)
        assert pr.returncode == 0, pr.stderr[-3000:]
        out = run([w / "count"])
        assert out.returncode == 0, out.stdout + out.stderr
        return key, dict((k, int(v)) for k, v in (line.split() for line in out.stdout.splitlines()))

    counted = dict(parallel(one, ["paper_second_order", "chua_hartley"]))
    for key, c in counted.items():
        code = emitted[(key, "double")][1]
        st = step_ops(code)
        graphs = {f.name: f.ops for f in code.functions}
        assert c["control_law"] == graphs["control_law"], (key, c)
        assert c["step_steady"] == c["step_worst"] == st.total, (key, c, st)
        assert st.total == st.input_gain + 1 + 2 * st.control_law + st.predict + st.correct + st.commit
        assert driver_ops(code)["step"] == st.total
        print(f"\n{key}: ops per step {st.total} = 2 x {st.control_law} (control_law) + {st.input_gain} "
              f"(input_gain) + 1 + integrator {st.integrator} (counted: {c['step_steady']})")


# --------------------------------------------------------------------------
# the size report with the step code

@pytest.mark.target
def test_size_report_with_step(controllers, emitted, tmp_path):
    require_toolchain()
    lines = []
    for key in ("paper_second_order", "chua_hartley"):
        rep = build_report(controllers[key], tmp_path / key)
        code = emitted[(key, "double")][1]
        p = code.name
        assert {"init", "step", "estimates", "sim_step", "smp_run"} <= set(rep.functions)
        assert rep.step_ops is not None and rep.ops["step"] == rep.step_ops.total
        assert rep.ops["step"] == 2 * rep.ops["control_law"] + rep.ops["input_gain"] + 1 + rep.step_ops.integrator
        for (t, prec), b in rep.builds.items():
            assert set(b.state_bytes) == {"ctrl", "ref", "sim", "smp"}
            assert b.state_bytes["ctrl"] >= _min_ctrl_bytes(emitted[(key, prec)][1])
            for f in ("init", "step", "smp_run"):
                fb = b.functions[f]
                assert fb.stack_kind == "static" and 0 <= fb.frame <= fb.stack < 2048, (t, prec, f, fb)
            assert b.functions["step"].stack >= b.functions["control_law"].stack
            assert b.functions["smp_run"].stack >= b.functions["step"].stack
            assert b.sections.data == 0 and b.sections.bss == 0
        text = format_report(rep)
        assert f"{p}_step: {rep.step_ops.total} floating-point operations" in text
        assert f"{p}_ctrl" in text
        row = lambda b: (f"{b.target:<9} {b.precision:<6} text {b.sections.text:>6} data {b.sections.data} "
                         f"bss {b.sections.bss} sizeof ctrl {b.state_bytes['ctrl']:>5} sim {b.state_bytes['sim']:>5} "
                         f"stack step {b.functions['step'].stack:>4} init {b.functions['init'].stack:>3} "
                         f"smp_run {b.functions['smp_run'].stack:>4}")
        lines.append(f"{p}: ops/step {rep.step_ops.total}")
        lines += ["  " + row(b) for b in rep.builds.values()]
    print("\n" + "\n".join(lines))


def test_size_report_measures_the_code_it_is_given(controllers, tmp_path):
    """build_report(emitted=...) compiles that code for its precision (what `fogen build
    --report` wrote, with its --history), and emits the other precision itself."""
    ctrl = controllers["paper_second_order"]
    written = emit(ctrl, "float", "double")           # float build, double history
    rep = build_report(ctrl, tmp_path, precisions=("float", "double"), targets=("host",), emitted=written)
    name = written.name
    assert (tmp_path / "host-float" / f"{name}.c").read_text() == written.files[f"{name}.c"]
    assert (tmp_path / "host-double" / f"{name}.c").read_text() == emit(ctrl, "double").files[f"{name}.c"]
    assert set(rep.builds) == {("host", "float"), ("host", "double")}

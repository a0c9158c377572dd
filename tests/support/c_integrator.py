"""Build the rendered C integrator into a shared library and drive it via
ctypes (tests and benchmarks only; nothing here is emitted).

The driver adds, around the rendered text, `fx_state_size()` and
`fx_run(...)`, which loops in C over the call sequence for a few built-in
right-hand sides:
    problem 0: f = -par[0] y                       (every component)
    problem 1: Chua-Hartley, dim 3 (the paper's plant, uncontrolled)
    problem 2: f = par[0] t^par[1] - par[2] y      (source term, pow from libm)
"""

from __future__ import annotations

import ctypes
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from fogen.codegen.integrator_c import double_literal, render_integrator
from fogen.fractional.fixed_memory import FixedMemoryScheme

from fogen.toolchain.cbuild import compile_shared, load
from fogen.toolchain.compilers import STRICT_FLAGS  # noqa: E402,F401  (re-exported for the tests)

_DRIVER = r"""
size_t fx_state_size(void);
long fx_run(int problem, const double *par, const double *y0, int graded,
            double t_end, long max_nodes, double *t_out, double *y_out, int *flag_out);

size_t fx_state_size(void) { return sizeof(fx_state); }

static void fx_rhs(int problem, const double *par, double t, const fx_real *y, fx_real *f)
{
    int i;
    if (problem == 1) {
        const double x1 = (double)y[0], x2 = (double)y[1], x3 = (double)y[2];
        f[0] = (fx_real)(x2 + (10.0 / 7.0) * (x1 - x1 * x1 * x1));
        f[1] = (fx_real)(x3 + 10.0 * x1 - x2);
        f[2] = (fx_real)(-(100.0 / 7.0) * x2);
        return;
    }
    for (i = 0; i < FX_DIM; ++i) {
        double v = -par[0] * (double)y[i];
        if (problem == 2) {
            v = par[0] * pow(t, par[1]) - par[2] * (double)y[i];
        }
        f[i] = (fx_real)v;
    }
}

long fx_run(int problem, const double *par, const double *y0, int graded,
            double t_end, long max_nodes, double *t_out, double *y_out, int *flag_out)
{
    fx_state s;
    fx_real y[FX_DIM], yp[FX_DIM], fp[FX_DIM], fy[FX_DIM];
    long n = 0;
    int i;
    for (i = 0; i < FX_DIM; ++i) {
        y[i] = (fx_real)y0[i];
    }
    fx_rhs(problem, par, 0.0, y, fy);
    fx_init(&s, y, fy, graded);
    for (;;) {
        const double t = (double)fx_next_time(&s);
        if (t > t_end * (1.0 + 1e-12) || n >= max_nodes) {
            break;
        }
        fx_predict(&s, yp);
        fx_rhs(problem, par, t, yp, fp);
        fx_correct(&s, fp, y);
        fx_rhs(problem, par, t, y, fy);
        fx_commit(&s, y, fy);
        if (t_out != 0) {
            t_out[n] = t;
        }
        if (y_out != 0) {
            for (i = 0; i < FX_DIM; ++i) {
                y_out[n * FX_DIM + i] = (double)y[i];
            }
        }
        if (flag_out != 0) {
            flag_out[n] = fx_beyond_horizon(&s);
        }
        ++n;
    }
    return n;
}
"""


def translation_unit(scheme: FixedMemoryScheme, dim: int, real: str = "double",
                     hist: str = "double", prefix: str = "fx", literal=None) -> str:
    lit = literal or (double_literal if real == "double" else (lambda x: "%.9ef" % x))
    hlit = double_literal if hist == "double" else (lambda x: "%.9ef" % x)
    hdr, src = render_integrator(scheme, prefix, dim, f"{prefix}_real", f"{prefix}_hist",
                                 lit, hist_literal=hlit)
    return (f"#include <stddef.h>\n#include <stdint.h>\n#include <math.h>\n"
            f"typedef {real} {prefix}_real;\ntypedef {hist} {prefix}_hist;\n"
            + hdr + "\n" + src)


def compile_check(text: str, extra=("-O2",)) -> None:
    """Compile `text` (a translation unit) with the strict flags; raises on any warning."""
    with tempfile.TemporaryDirectory() as d:
        c = Path(d) / "tu.c"
        c.write_text(text)
        r = subprocess.run(["gcc", *STRICT_FLAGS, *extra, "-c", str(c), "-o", str(Path(d) / "tu.o")],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError("gcc failed:\n" + r.stderr)


class CIntegrator:
    """ctypes handle on a compiled integrator + driver."""

    def __init__(self, scheme: FixedMemoryScheme, dim: int, real: str = "double",
                 hist: str = "double", opt: str = "-O2"):
        self.scheme = scheme
        self.dim = dim
        self.real = real
        text = translation_unit(scheme, dim, real, hist) + _DRIVER
        # fogen's private, digest-checked compile cache (not a shared /tmp folder: loading runs code)
        self.lib = load(compile_shared({"fx.c": text}, "fx.c", opt))
        L = self.lib
        rt = ctypes.c_double if real == "double" else ctypes.c_float
        self.rt = rt
        L.fx_state_size.restype = ctypes.c_size_t
        arr = np.ctypeslib.ndpointer(dtype=np.float64 if real == "double" else np.float32,
                                     flags="C_CONTIGUOUS")
        L.fx_init.argtypes = [ctypes.c_void_p, arr, arr, ctypes.c_int]
        L.fx_next_time.argtypes = [ctypes.c_void_p]
        L.fx_next_time.restype = rt
        L.fx_predict.argtypes = [ctypes.c_void_p, arr]
        L.fx_correct.argtypes = [ctypes.c_void_p, arr, arr]
        L.fx_commit.argtypes = [ctypes.c_void_p, arr, arr]
        L.fx_beyond_horizon.argtypes = [ctypes.c_void_p]
        L.fx_beyond_horizon.restype = ctypes.c_int
        dp = ctypes.POINTER(ctypes.c_double)
        L.fx_run.argtypes = [ctypes.c_int, dp, dp, ctypes.c_int, ctypes.c_double, ctypes.c_long,
                             dp, dp, ctypes.POINTER(ctypes.c_int)]
        L.fx_run.restype = ctypes.c_long
        self.np_real = np.float64 if real == "double" else np.float32

    # -- step-by-step API (a fresh state buffer per State) ---------------
    def new_state(self):
        return ctypes.create_string_buffer(self.lib.fx_state_size())

    def vec(self, v):
        return np.ascontiguousarray(np.atleast_1d(v), dtype=self.np_real)

    def init(self, st, y0, f0, graded=True):
        self.lib.fx_init(st, self.vec(y0), self.vec(f0), int(bool(graded)))

    def next_time(self, st) -> float:
        return float(self.lib.fx_next_time(st))

    def predict(self, st):
        out = np.zeros(self.dim, dtype=self.np_real)
        self.lib.fx_predict(st, out)
        return out

    def correct(self, st, fp):
        out = np.zeros(self.dim, dtype=self.np_real)
        self.lib.fx_correct(st, self.vec(fp), out)
        return out

    def commit(self, st, y, fy):
        self.lib.fx_commit(st, self.vec(y), self.vec(fy))

    def beyond_horizon(self, st) -> bool:
        return bool(self.lib.fx_beyond_horizon(st))

    # -- loop in C -------------------------------------------------------
    def run(self, problem: int, par, y0, t_end: float, graded=True, store=True):
        """Returns (t, y, flags) for all nodes after t = 0 (start-up included)."""
        par = np.ascontiguousarray(par, dtype=np.float64)
        y0 = np.ascontiguousarray(np.atleast_1d(y0), dtype=np.float64)
        h = self.scheme.h
        max_nodes = int(round(t_end / h)) + 64
        dp = ctypes.POINTER(ctypes.c_double)
        if store:
            t = np.zeros(max_nodes)
            y = np.zeros((max_nodes, self.dim))
            fl = np.zeros(max_nodes, dtype=np.intc)
            args = (t.ctypes.data_as(dp), y.ctypes.data_as(dp), fl.ctypes.data_as(ctypes.POINTER(ctypes.c_int)))
        else:
            args = (None, None, None)
        n = self.lib.fx_run(int(problem), par.ctypes.data_as(dp), y0.ctypes.data_as(dp), int(bool(graded)),
                            float(t_end), max_nodes, *args)
        if not store:
            return n
        return t[:n], y[:n], fl[:n].astype(bool)

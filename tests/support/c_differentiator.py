"""Build the shipped C differentiator (templates/ref.{h,c}.j2, the <name>_ref_* of every
firmware build, rendered on its own by fogen.codegen.differentiator_c) into a shared
library and drive it via ctypes (tests and benchmarks only; nothing here is emitted).

The driver adds, around the rendered text (prefix fd: fd_ref, fd_ref_init, fd_ref_step,
fd_ref_beyond_horizon, fd_ref_size):
    fd_run(r, n, out, flags, set_k, k0, k_end)
                              fd_ref_init(&s, r[0]); optionally s.k = k0 (test hook for the
                              saturating counter); out[i] = fd_ref_step(&s, r[i+1]),
                              flags[i] = fd_ref_beyond_horizon(&s), i < n; *k_end = s.k
    fd_guarded(r, n, out)     the same run with the state between two 64-byte guard
                              blocks; returns the number of guard bytes changed
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from fogen.codegen.differentiator_c import render_differentiator
from fogen.codegen.integrator_c import double_literal
from fogen.fractional.differentiator import DifferentiatorScheme

STRICT_FLAGS = [
    "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wconversion",
    "-Wdouble-promotion", "-Wshadow", "-Wmissing-prototypes", "-Wstrict-prototypes",
    "-Wundef", "-Wcast-qual",
]
_WARN = [f for f in STRICT_FLAGS if f not in ("-std=c99", "-Wmissing-prototypes", "-Wstrict-prototypes")]
COMPILERS = {
    "gcc": ["gcc", *STRICT_FLAGS, "-Wvla", "-O2"],
    "clang": ["clang", *STRICT_FLAGS, "-Wvla", "-O2"],
    "g++": ["g++", "-x", "c++", "-std=c++11", *_WARN, "-Wmissing-declarations", "-O2"],
}

_DRIVER = r"""
void fd_run(const fd_real *r, long n, fd_real *out, int *flags, int set_k, uint32_t k0, uint32_t *k_end);
long fd_guarded(const fd_real *r, long n, fd_real *out);

void fd_run(const fd_real *r, long n, fd_real *out, int *flags, int set_k, uint32_t k0, uint32_t *k_end)
{
    fd_ref s;
    long i;
    fd_ref_init(&s, r[0]);
    if (set_k) {
        s.k = k0;
    }
    for (i = 0; i < n; ++i) {
        const fd_real v = fd_ref_step(&s, r[i + 1]);
        if (out != 0) {
            out[i] = v;
        }
        if (flags != 0) {
            flags[i] = (int)fd_ref_beyond_horizon(&s);
        }
    }
    if (k_end != 0) {
        *k_end = s.k;
    }
}

struct fd_guarded_state {
    unsigned char pre[64];
    fd_ref s;
    unsigned char post[64];
};

long fd_guarded(const fd_real *r, long n, fd_real *out)
{
    struct fd_guarded_state g;
    long i, changed = 0;
    for (i = 0; i < 64; ++i) {
        g.pre[i] = 0xA5;
        g.post[i] = 0x5A;
    }
    fd_ref_init(&g.s, r[0]);
    for (i = 0; i < n; ++i) {
        out[i] = fd_ref_step(&g.s, r[i + 1]);
    }
    for (i = 0; i < 64; ++i) {
        changed += (g.pre[i] != 0xA5) + (g.post[i] != 0x5A);
    }
    return changed;
}
"""


def float_literal(x: float) -> str:
    """Exact C float literal of float32(x) (what the float twin uses), like cprinter's."""
    return "%.9ef" % float(np.float32(x))


def translation_unit(scheme: DifferentiatorScheme, real: str = "double", hist: str = "double",
                     prefix: str = "fd", driver: bool = True) -> str:
    """The shipped differentiator as one translation unit (samples of type `real`, history
    `hist`; tables as the cprinter writes them), with the test driver (prefix fd only)."""
    hdr, src = render_differentiator(scheme, prefix, real, hist, double_literal if hist == "double" else float_literal)
    return hdr + "\n" + src + (_DRIVER if driver else "")


def compile_check(text: str, compiler: str = "gcc") -> None:
    """Compile `text` with the strict flags of `compiler`; raises on any warning."""
    with tempfile.TemporaryDirectory() as d:
        c = Path(d) / "tu.c"
        c.write_text(text)
        r = subprocess.run([*COMPILERS[compiler], "-c", str(c), "-o", str(Path(d) / "tu.o")],
                           capture_output=True, text=True)
        if r.returncode != 0 or r.stderr.strip():
            raise RuntimeError(f"{compiler} failed:\n" + r.stderr)


class CDifferentiator:
    """ctypes handle on a compiled differentiator + driver."""

    def __init__(self, scheme: DifferentiatorScheme, real: str = "double", hist: str = "double",
                 opt: str = "-O2", build_dir: str | None = None):
        self.scheme = scheme
        self.real = real
        text = translation_unit(scheme, real, hist)
        key = hashlib.sha256((text + opt).encode()).hexdigest()[:16]
        bdir = Path(build_dir or os.path.join(tempfile.gettempdir(), f"fogen_refdiff_{os.getuid()}"))
        bdir.mkdir(parents=True, exist_ok=True)
        so = bdir / f"fd_{key}.so"
        if not so.exists():
            c = bdir / f"fd_{key}.{os.getpid()}.c"
            c.write_text(text)
            tmp = bdir / f"fd_{key}.{os.getpid()}.so"
            r = subprocess.run(["gcc", *STRICT_FLAGS, opt, "-fPIC", "-shared", str(c), "-o", str(tmp)],
                               capture_output=True, text=True)
            if r.returncode != 0:
                raise RuntimeError("gcc failed:\n" + r.stderr)
            os.replace(tmp, so)
            c.unlink()
        self.lib = L = ctypes.CDLL(str(so))
        self.np_real = np.float64 if real == "double" else np.float32
        rt = ctypes.c_double if real == "double" else ctypes.c_float
        L.fd_ref_size.restype = ctypes.c_uint32
        L.fd_ref_init.argtypes = [ctypes.c_void_p, rt]
        L.fd_ref_step.argtypes = [ctypes.c_void_p, rt]
        L.fd_ref_step.restype = rt
        L.fd_ref_beyond_horizon.argtypes = [ctypes.c_void_p]
        L.fd_ref_beyond_horizon.restype = ctypes.c_int32
        arr = np.ctypeslib.ndpointer(dtype=self.np_real, flags="C_CONTIGUOUS")
        L.fd_run.argtypes = [arr, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                             ctypes.c_uint32, ctypes.POINTER(ctypes.c_uint32)]
        L.fd_run.restype = None
        L.fd_guarded.argtypes = [arr, ctypes.c_long, arr]
        L.fd_guarded.restype = ctypes.c_long

    def state_size(self) -> int:
        return int(self.lib.fd_ref_size())

    # -- step-by-step API --------------------------------------------------
    def new_state(self):
        return ctypes.create_string_buffer(self.state_size())

    def init(self, st, r0) -> None:
        self.lib.fd_ref_init(st, float(r0))

    def step(self, st, r) -> float:
        return float(self.lib.fd_ref_step(st, float(r)))

    def beyond_horizon(self, st) -> bool:
        return bool(self.lib.fd_ref_beyond_horizon(st))

    # -- loop in C -----------------------------------------------------------
    def samples(self, r) -> np.ndarray:
        return np.ascontiguousarray(r, dtype=self.np_real)

    def run(self, r, k0: int | None = None, store: bool = True):
        """r_0..r_N -> (out[N], beyond[N], k after the run); store=False: outputs not kept."""
        r = self.samples(r)
        n = r.size - 1
        out = np.zeros(n, dtype=self.np_real) if store else None
        flags = np.zeros(n, dtype=np.intc) if store else None
        k_end = ctypes.c_uint32(0)
        self.lib.fd_run(r, n, out.ctypes.data if store else None, flags.ctypes.data if store else None,
                        int(k0 is not None), int(k0 or 0), ctypes.byref(k_end))
        if not store:
            return None, None, k_end.value
        return out, flags.astype(bool), k_end.value

    def guarded(self, r):
        """(out, number of guard bytes around the state that changed)."""
        r = self.samples(r)
        out = np.zeros(r.size - 1, dtype=self.np_real)
        changed = self.lib.fd_guarded(r, r.size - 1, out)
        return out, int(changed)

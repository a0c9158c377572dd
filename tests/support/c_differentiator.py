"""Build the rendered C differentiator into a shared library and drive it via
ctypes (tests and benchmarks only; nothing here is emitted).

The driver adds, around the rendered text (prefix fd):
    fd_state_size()           sizeof(fd_state)
    fd_run(r, n, out, flags, set_k, k0, k_end)
                              fd_init(&s, r[0]); optionally s.k = k0 (test hook for the
                              saturating counter); out[i] = fd_step(&s, r[i+1]),
                              flags[i] = fd_beyond_horizon(&s), i < n; *k_end = s.k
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

from fogen.fractional.c_render import double_literal, render_differentiator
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
size_t fd_state_size(void);
void fd_run(const fd_real *r, long n, fd_real *out, int *flags, int set_k, unsigned long k0,
            unsigned long *k_end);
long fd_guarded(const fd_real *r, long n, fd_real *out);

size_t fd_state_size(void) { return sizeof(fd_state); }

void fd_run(const fd_real *r, long n, fd_real *out, int *flags, int set_k, unsigned long k0,
            unsigned long *k_end)
{
    fd_state s;
    long i;
    fd_init(&s, r[0]);
    if (set_k) {
        s.k = k0;
    }
    for (i = 0; i < n; ++i) {
        const fd_real v = fd_step(&s, r[i + 1]);
        if (out != 0) {
            out[i] = v;
        }
        if (flags != 0) {
            flags[i] = fd_beyond_horizon(&s);
        }
    }
    if (k_end != 0) {
        *k_end = s.k;
    }
}

struct fd_guarded_state {
    unsigned char pre[64];
    fd_state s;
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
    fd_init(&g.s, r[0]);
    for (i = 0; i < n; ++i) {
        out[i] = fd_step(&g.s, r[i + 1]);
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
    lit = double_literal if real == "double" else float_literal
    hlit = double_literal if hist == "double" else float_literal
    hdr, src = render_differentiator(scheme, prefix, f"{prefix}_real", f"{prefix}_hist", lit,
                                     hist_literal=hlit)
    text = (f"#include <stddef.h>\ntypedef {real} {prefix}_real;\ntypedef {hist} {prefix}_hist;\n"
            + hdr + "\n" + src)
    return text + (_DRIVER if driver else "")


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
        bdir = Path(build_dir or os.path.join(tempfile.gettempdir(), f"fogen_fracdiff_{os.getuid()}"))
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
        L.fd_state_size.restype = ctypes.c_size_t
        L.fd_init.argtypes = [ctypes.c_void_p, rt]
        L.fd_step.argtypes = [ctypes.c_void_p, rt]
        L.fd_step.restype = rt
        L.fd_beyond_horizon.argtypes = [ctypes.c_void_p]
        L.fd_beyond_horizon.restype = ctypes.c_int
        arr = np.ctypeslib.ndpointer(dtype=self.np_real, flags="C_CONTIGUOUS")
        L.fd_run.argtypes = [arr, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                             ctypes.c_ulong, ctypes.POINTER(ctypes.c_ulong)]
        L.fd_run.restype = None
        L.fd_guarded.argtypes = [arr, ctypes.c_long, arr]
        L.fd_guarded.restype = ctypes.c_long

    def state_size(self) -> int:
        return int(self.lib.fd_state_size())

    # -- step-by-step API --------------------------------------------------
    def new_state(self):
        return ctypes.create_string_buffer(self.state_size())

    def init(self, st, r0) -> None:
        self.lib.fd_init(st, float(r0))

    def step(self, st, r) -> float:
        return float(self.lib.fd_step(st, float(r)))

    def beyond_horizon(self, st) -> bool:
        return bool(self.lib.fd_beyond_horizon(st))

    # -- loop in C -----------------------------------------------------------
    def samples(self, r) -> np.ndarray:
        return np.ascontiguousarray(r, dtype=self.np_real)

    def run(self, r, k0: int | None = None, store: bool = True):
        """r_0..r_N -> (out[N], beyond[N], k after the run); store=False: outputs not kept."""
        r = self.samples(r)
        n = r.size - 1
        out = np.zeros(n, dtype=self.np_real) if store else None
        flags = np.zeros(n, dtype=np.intc) if store else None
        k_end = ctypes.c_ulong(0)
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

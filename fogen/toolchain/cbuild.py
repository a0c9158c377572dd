"""Compile emitted C on the host and load it with ctypes.

Used by `fogen verify`, `fogen simulate` and the tests. The flags are the
strict set the emitted code promises to pass without warnings.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from fogen.core.errors import FogenError

from fogen.toolchain.compilers import STRICT_FLAGS, host_cc as find_cc  # noqa: F401  (re-exported)


def cache_dir() -> Path:
    base = Path(os.environ.get("FOGEN_CACHE", Path(tempfile.gettempdir()) / f"fogen-cache-{os.getuid()}"))
    base.mkdir(parents=True, exist_ok=True)
    return base


def compile_shared(files: dict[str, str], main_source: str, opt: str = "-O2") -> Path:
    """Compile `main_source` (a key of files) to a shared library, cached by content."""
    key = hashlib.sha256(repr(sorted(files.items())).encode() + main_source.encode() + opt.encode()).hexdigest()[:20]
    out_dir = cache_dir() / key
    lib = out_dir / "lib.so"
    if lib.exists():
        return lib
    tmp = Path(tempfile.mkdtemp(dir=cache_dir()))
    for name, text in files.items():
        (tmp / name).write_text(text)
    cmd = [find_cc(), *STRICT_FLAGS, opt, "-fPIC", "-shared", main_source, "-o", "lib.so", "-lm"]
    proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
    if proc.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        raise FogenError(f"C compilation failed: {' '.join(cmd)}\n{proc.stderr.strip()}")
    try:
        os.replace(tmp, out_dir)
    except OSError:          # another process won the race: use theirs
        shutil.rmtree(tmp, ignore_errors=True)
    return lib


def load(lib: Path) -> ctypes.CDLL:
    return ctypes.CDLL(str(lib))


class CFunctions:
    """ctypes access to the emitted expression functions of one build."""

    def __init__(self, lib: ctypes.CDLL, prefix: str, functions, precision: str, work_size: int):
        import numpy as np

        self._np = np
        self.dtype = np.float64 if precision == "double" else np.float32
        self.ctype = ctypes.c_double if precision == "double" else ctypes.c_float
        self.work = np.zeros(work_size, dtype=self.dtype)
        self.meta = {f.name: f for f in functions}
        self.cfuncs = {}
        for f in functions:
            cf = getattr(lib, f"{prefix}_{f.name}")
            cf.restype = None
            cf.argtypes = ([self.ctype if p.scalar else ctypes.c_void_p for p in f.inputs]
                           + [ctypes.c_void_p] * (len(f.outputs) + 1))
            self.cfuncs[f.name] = cf

    # the thin C wrappers around <name>_control_law, as (function, output index)
    WRAPPERS = {"control": ("control_law", 0), "adaptive_law": ("control_law", 1)}

    def __call__(self, name: str, *args):
        """Call `name` with inputs in port order; returns one array per output port."""
        if name in self.WRAPPERS:
            fused, k = self.WRAPPERS[name]
            return [self(fused, *args)[k]]
        np = self._np
        f = self.meta[name]
        keep, cargs = [], []
        for p, a in zip(f.inputs, args, strict=True):
            if p.scalar:
                cargs.append(float(a))
            else:
                arr = np.ascontiguousarray(a, dtype=self.dtype)
                if arr.shape != (p.size,):
                    raise ValueError(f"{name}: {p.name} must have {p.size} values")
                keep.append(arr)
                cargs.append(arr.ctypes.data)
        outs = [np.zeros(p.size, dtype=self.dtype) for p in f.outputs]
        self.cfuncs[name](*cargs, *(o.ctypes.data for o in outs), self.work.ctypes.data)
        return outs

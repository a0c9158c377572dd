"""ctypes bindings of an emitted library, driven by its manifest.

    lib = bind(ctypes.CDLL(path), manifest)
    lib.step(ctrl_buffer, t, x_array, r, dr, u_out)     # argtypes/restype from the manifest
    z, alpha = lib.evaluate("errors", x, r, dr, est)    # inputs only; outputs and work allocated

Scalars go by value (float), arrays and struct pointers as addresses
(numpy arrays are converted: `as_array`), so no caller copies sizes,
struct offsets or signatures from the header.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from fogen.codegen.manifest import Manifest
from fogen.codegen.signatures import STRUCTS, CSignature, size_value
from fogen.core.precision import Precision

_INT_KINDS = {"i32": ctypes.c_int32, "u32": ctypes.c_uint32, "status": ctypes.c_int}   # status: the enum (int)


class BoundFunction:
    """One C function with its signature; arrays are checked against their sizes."""

    def __init__(self, cfunc, sig: CSignature, real, dtype, sizes: dict[str, int]):
        self.sig, self.real, self.dtype = sig, real, dtype
        self.cfunc = cfunc
        cfunc.argtypes = [self._ctype(p) for p in sig.params]
        cfunc.restype = None if sig.returns == "void" else (real if sig.returns == "real" else _INT_KINDS[sig.returns])
        self.sizes = [None if p.size in (None, "*") or p.kind in STRUCTS else size_value(p.size, sizes)
                      for p in sig.params]

    def _ctype(self, p):
        if p.kind in STRUCTS or p.size is not None or p.direction != "in":
            return ctypes.c_void_p
        return self.real if p.kind == "real" else _INT_KINDS[p.kind]

    def __call__(self, *args):
        if len(args) != len(self.sig.params):
            raise TypeError(f"{self.sig.name} takes {len(self.sig.params)} arguments, got {len(args)}")
        cargs = []
        for p, size, a in zip(self.sig.params, self.sizes, args):
            if isinstance(a, np.ndarray):
                if a.dtype != self.dtype and p.kind == "real":
                    raise TypeError(f"{self.sig.name}: {p.name} must be {self.dtype.__name__}, got {a.dtype}")
                if not a.flags.c_contiguous:
                    raise TypeError(f"{self.sig.name}: {p.name} must be C-contiguous")
                if size is not None and a.size < size:
                    raise ValueError(f"{self.sig.name}: {p.name} needs {size} values, got {a.size}")
                cargs.append(a.ctypes.data)
            else:
                cargs.append(a)
        return self.cfunc(*cargs)


class Library:
    """Every function of the manifest, as attributes (lib.step, lib.sim_init, ...)."""

    def __init__(self, cdll: ctypes.CDLL, manifest: Manifest):
        self.manifest = manifest
        self.precision = Precision(manifest.precision)
        self.real = self.precision.ctype
        self.dtype = np.dtype(self.precision.numpy)
        self._functions = {sig.name: BoundFunction(getattr(cdll, f"{manifest.name}_{sig.name}"), sig, self.real,
                                                   self.dtype.type, manifest.sizes)
                           for sig in manifest.functions}
        self._cdll = cdll
        self._work_memory = np.zeros(0, dtype=self.dtype)      # evaluate's `work`, grown to what it needs

    def __getattr__(self, name: str) -> BoundFunction:
        try:
            return self.__dict__["_functions"][name]
        except KeyError:
            raise AttributeError(f"{self.manifest.name}: no emitted function {name!r}") from None

    def has(self, name: str) -> bool:
        return name in self._functions

    def as_array(self, values: Any) -> np.ndarray:
        """values as a C-contiguous array of the build's scalar type."""
        return np.ascontiguousarray(values, dtype=self.dtype)

    def evaluate(self, name: str, *inputs: Any) -> list[np.ndarray]:
        """An emitted function called with its inputs only (the manifest's `in` parameters, in
        order; scalars as numbers, arrays as anything numpy reads, checked to their exact
        size): returns one array per `out` parameter (a scalar output as one value), the
        `work` memory being this Library's own. For the expression functions and their
        wrappers (errors, control_law, control, adaptive_law, input_gain, plant_rhs)."""
        fn = getattr(self, name)
        ins = [p for p in fn.sig.params if p.direction == "in"]
        if len(inputs) != len(ins):
            raise TypeError(f"{name} takes {len(ins)} inputs ({', '.join(p.name for p in ins)}), got {len(inputs)}")
        values = iter(inputs)
        args, outs = [], []
        for p, size in zip(fn.sig.params, fn.sizes):
            if p.kind in STRUCTS:
                raise TypeError(f"{name} takes a struct ({p.name}): call lib.{name} with lib.struct(...)")
            if p.direction == "in":
                value = next(values)
                if size is None and p.size is None:
                    args.append(float(value))
                    continue
                arr = self.as_array(value)
                if size is not None and arr.shape != (size,):
                    raise ValueError(f"{name}: {p.name} must have {size} values, got shape {arr.shape}")
                args.append(arr)
            elif p.name == "work":
                args.append(self._work(size))
            else:
                out = np.zeros(1 if size is None else size, dtype=self.dtype)
                outs.append(out)
                args.append(out)
        fn(*args)
        return outs

    def _work(self, size: int) -> np.ndarray:
        if self._work_memory.size < size:
            self._work_memory = np.zeros(size, dtype=self.dtype)
        return self._work_memory

    def struct(self, kind: str) -> ctypes.Array:
        """Zeroed caller-owned memory for a <name>_ctrl, _sim or _smp (size from <kind>_size())."""
        return (ctypes.c_char * int(getattr(self, f"{kind}_size")()))()


def bind(cdll: ctypes.CDLL, manifest: Manifest) -> Library:
    return Library(cdll, manifest)


def open_library(code) -> Library:
    """The emitted files of a build (EmittedCode or pipeline.EmittedFiles) compiled for this
    host (the private compile cache: fogen.toolchain.cbuild) and bound from their manifest."""
    from fogen.toolchain.cbuild import compile_shared, load

    return bind(load(compile_shared(code.files, code.manifest.files["source"])), code.manifest)

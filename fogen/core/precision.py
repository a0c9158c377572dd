"""The scalar precisions of the emitted C and what each implies.

One home for everything that depends on double vs float: the C type, the
libm suffix, the smallest normal number (floor of eps in sg, see
docs/method.md#epsilon-underflow), the largest finite value (a constant
beyond it cannot be printed), the default G_MIN below which the step refuses
to divide by g(x), and the numpy/ctypes types that talk to the C.
"""

from __future__ import annotations

import ctypes
import enum

import numpy as np


class Precision(enum.StrEnum):
    DOUBLE = "double"
    FLOAT = "float"

    @property
    def c_type(self) -> str:
        return self.value

    @property
    def libm_suffix(self) -> str:
        """sinf, sqrtf, ... in float; sin, sqrt, ... in double."""
        return "f" if self is Precision.FLOAT else ""

    @property
    def smallest_normal(self) -> float:
        return float(np.finfo(self.numpy).tiny)

    @property
    def max_finite(self) -> float:
        return float(np.finfo(self.numpy).max)

    @property
    def g_min(self) -> float:
        """Default <NAME>_G_MIN: the smallest |g(x)| the controller divides by."""
        return 1e-9 if self is Precision.DOUBLE else 1e-6

    @property
    def numpy(self) -> type:
        return np.float64 if self is Precision.DOUBLE else np.float32

    @property
    def ctype(self) -> type:
        return ctypes.c_double if self is Precision.DOUBLE else ctypes.c_float

    @property
    def bytes(self) -> int:
        return 8 if self is Precision.DOUBLE else 4


PRECISIONS = tuple(p.value for p in Precision)

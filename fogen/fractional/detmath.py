"""Deterministic double-precision kernels for the scheme design.

Every number the generator emits must be the same on every machine: the same
spec gives the same bytes whatever the CPU, the BLAS kernel or the thread count.
Ordinary numpy code does not promise that.  BLAS and LAPACK (matrix products,
least squares) pick kernels by CPU and split sums over threads, numpy's
reductions and its exp/log/power ufuncs dispatch on the CPU's vector
extensions, and the C library's exp, log and pow have FMA variants.  Each
choice changes the last bits, and the ill-conditioned kernel fit amplifies
them (measured: 1e-8 relative in the emitted mode tables).

The functions here use only what IEEE 754 rounds exactly, elementwise:
+, -, *, /, sqrt, rint, ldexp, comparisons, and sums in a fixed order
(`np.cumsum`, a recurrence, leaves no room to reorder).  The transcendental
values the design needs are either computed here from those operations
(`exp`) or computed by mpmath (pure integer arithmetic) and rounded once.
So the results depend on neither the CPU nor the numpy build.  They are
not bit-equal to numpy's exp or lstsq, only close to them: `exp` is within
2 ulp of the exact value, and `lstsq` is a backward-stable Householder QR.

    exp(x)            e^x, elementwise, x <= 709 (0 below -745.2)
    seq_sum(a, axis)  sum from left to right, starting at 0
    lstsq(A, b, rcond)  least squares by Householder QR with column pivoting;
                        columns past the numerical rank (|R_jj| <= rcond |R_00|) get 0
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["exp", "seq_sum", "lstsq"]

# Cody-Waite split of ln 2 (fdlibm): LN2_HI has 32 significant bits, so k LN2_HI is exact
# for |k| < 2^21; INV_LN2 = 1/ln 2 rounded.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00
_TAYLOR = tuple(1.0 / math.factorial(n) for n in range(14))   # n! is exact in a double here
_EXP_MIN = -745.2                                             # e^x rounds to 0 below this
_EXP_MAX = 709.0


def exp(x) -> np.ndarray:
    """e^x for each element of x (float64), from exactly rounded operations only.

    x = k ln2 + r with |r| <= ln2/2 (Cody-Waite), e^r by its Taylor polynomial of
    degree 13 (truncation < 5e-18 relative) in Horner form, then e^x = 2^k e^r
    by ldexp (exact, or one rounding into the subnormal range)."""
    x = np.asarray(x, dtype=np.float64)
    if np.any(x > _EXP_MAX) or np.any(np.isnan(x)):
        raise ValueError("detmath.exp: argument above 709 or NaN")
    xc = np.maximum(x, _EXP_MIN)
    k = np.rint(xc * _INV_LN2)
    r = (xc - k * _LN2_HI) - k * _LN2_LO
    p = np.full_like(r, _TAYLOR[13])
    for c in _TAYLOR[12::-1]:
        p = p * r + c
    out = np.ldexp(p, k.astype(np.int64))
    return np.where(x < _EXP_MIN, 0.0, out)


def seq_sum(a, axis: int = 0) -> np.ndarray:
    """Sum along `axis` from left to right, starting from 0 (a fixed order: np.sum is
    pairwise and its blocking depends on the vector extension)."""
    a = np.asarray(a, dtype=np.float64)
    if a.shape[axis] == 0:
        return np.zeros(a.shape[:axis] + a.shape[axis + 1:])
    return np.take(np.cumsum(a, axis=axis), -1, axis=axis)


def lstsq(A, b, rcond: float = 1e-15) -> np.ndarray:
    """min ||A w - b||_2 by Householder QR with column pivoting (largest remaining
    column norm first, the first one on ties). Columns past the numerical rank r
    (|R_rr| <= rcond |R_00|) get weight 0 (the basic solution). Every inner product
    is a seq_sum, so the result is the same on every machine."""
    A = np.array(A, dtype=np.float64)
    b = np.array(b, dtype=np.float64).reshape(-1)
    n_rows, n_cols = A.shape
    if b.shape[0] != n_rows:
        raise ValueError("detmath.lstsq: A and b differ in rows")
    perm = np.arange(n_cols)
    diag = []
    steps = min(n_rows, n_cols)
    for j in range(steps):
        norms = np.sqrt(seq_sum(A[j:, j:] * A[j:, j:], axis=0))
        p = j + int(np.argmax(norms))
        if p != j:
            A[:, [j, p]] = A[:, [p, j]]
            perm[[j, p]] = perm[[p, j]]
        col_norm = float(norms[p - j])
        if col_norm == 0.0 or (diag and col_norm <= rcond * abs(diag[0])):
            break
        v = A[j:, j].copy()
        beta = -col_norm if v[0] >= 0.0 else col_norm      # R_jj, of the sign that avoids cancellation
        v[0] = v[0] - beta
        vv = float(seq_sum(v * v))
        scale = 2.0 / vv
        A[j:, j:] = A[j:, j:] - np.outer(v, seq_sum(v[:, None] * A[j:, j:], axis=0) * scale)
        b[j:] = b[j:] - v * (float(seq_sum(v * b[j:])) * scale)
        A[j, j] = beta
        A[j + 1:, j] = 0.0
        diag.append(beta)
    rank = len(diag)
    w = np.zeros(n_cols)
    for i in range(rank - 1, -1, -1):               # back substitution R w = Q^T b
        acc = b[i] - float(seq_sum(A[i, i + 1:rank] * w[i + 1:rank]))
        w[i] = acc / A[i, i]
    out = np.zeros(n_cols)
    out[perm] = w
    return out

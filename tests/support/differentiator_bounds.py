"""Error bounds of the fixed-memory Caputo differentiator and the exact derivative they are
measured against (tests/test_fractional_differentiator.py and its long run,
benchmarks/differentiator_long_run.py)."""

from __future__ import annotations

import math

import numpy as np

from fogen.fractional.caputo import reference_signal


def exact(expr, alpha, tt):
    return reference_signal(expr, alpha).caputo(tt)


def l1_bound(alpha, r2max, h):
    """Standard L1 truncation bound for r in C^2 (Sun & Wu 2006):
    |L1 - D^alpha r| <= [(1-a)/12 + 2^(2-a)/(2-a) - (1 + 2^-a)] / Gamma(2-a) max|r''| h^(2-a).
    Nearly sharp for alpha -> 1 (r = t^2 reaches 0.998 of it at alpha = 0.98)."""
    a = alpha
    c = ((1 - a) / 12 + 2 ** (2 - a) / (2 - a) - (1 + 2 ** -a)) / math.gamma(2 - a)
    return c * r2max * h ** (2 - a)


def soe_bound(s, r1max, tt):
    """|fixed - full-memory L1| <= tol/Gamma(1-a) int_{Kh}^t tau^-a |r'| <= tol max|r'| t^(1-a)/Gamma(2-a)."""
    return s.tol * r1max * np.asarray(tt) ** (1 - s.alpha) / math.gamma(2 - s.alpha)

"""The L1 scheme: the Caputo derivative of sampled data.

For 0 < alpha < 1 the Caputo derivative from t_0 is

    D^a g(t) = 1/Gamma(1-a) int_{t_0}^t (t - s)^{-a} g'(s) ds.

The L1 scheme replaces g by its piecewise-linear interpolant on the nodes
t_0 < t_1 < ... < t_N and integrates the kernel exactly on every interval:

    D^a g(t_k) ~ 1/Gamma(2-a) sum_{j=0}^{k-1} (g_{j+1} - g_j)/(t_{j+1} - t_j)
                                 [(t_k - t_j)^{1-a} - (t_k - t_{j+1})^{1-a}].

On a uniform grid t_j = t_0 + j h this is the discrete convolution

    D^a g(t_k) ~ sum_{j=0}^{k-1} b_{k-1-j} (g_{j+1} - g_j),
    b_m = h^{-a}/Gamma(2-a) ((m + 1)^{1-a} - m^{1-a})      (weights.l1_weights),

with error O(h^{2-a}) for g in C^2 (Lin and Xu 2007, Sun and Wu 2006). It is exact
when g is linear on every interval (the interpolant is then g itself). At a = 1 the
kernel limit gives the backward difference (g_k - g_{k-1})/(t_k - t_{k-1}).
D^a g(t_0) = 0 (empty sum).

The simulator's fixed-memory integrator records graded start-up substeps first and
uniform nodes after them (uniform_start). caputo_l1 sums the start-up intervals
directly and the uniform tail as an FFT convolution; caputo_l1_direct is the
O(N^2) term-by-term reference. l1_error_estimate compares the result at step h
with the result on every other uniform node (step 2h): for smooth g, with error
C h^{2-a} at step h, the difference is (2^{2-a} - 1) C h^{2-a}, between 1 and 3
times that error (an overestimate).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import gamma

from fogen.fractional.weights import l1_weights

UNIFORM_RTOL = 1e-6       # a step within this relative distance of the final step counts as uniform
MAX_NONUNIFORM = 256      # start-up nodes handled by the direct (non-uniform) sum

__all__ = ["caputo_l1", "caputo_l1_direct", "l1_error_estimate", "l1_error_series", "uniform_start"]


def uniform_start(t: np.ndarray) -> int:
    """Index s such that t[s:] is uniform (steps equal to the last step within
    UNIFORM_RTOL) and t[s-1] -> t[s] is not: the fixed-memory integrator records its
    graded start-up substeps in [0, nb h] first, then uniform nodes p h."""
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0:
        return 0
    if np.any(dt <= 0):
        raise ValueError("the t column must be strictly increasing")
    bad = np.flatnonzero(np.abs(dt - dt[-1]) > UNIFORM_RTOL * dt[-1])
    return int(bad[-1] + 1) if bad.size else 0


def _pow1ma(x: np.ndarray, alpha: float) -> np.ndarray:
    """x^(1 - alpha) for x >= 0 with 0^(1-alpha) = 0 also at alpha = 1 (the kernel's limit)."""
    x = np.asarray(x, dtype=float)
    out = np.zeros_like(x)
    pos = x > 0
    out[pos] = x[pos] ** (1.0 - alpha)
    return out


def _check(t: np.ndarray, g: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    g = np.asarray(g, dtype=float)
    if t.shape != g.shape or t.ndim != 1:
        raise ValueError("t and g must be 1-D arrays of the same length")
    if not 0 < alpha <= 1:
        raise ValueError(f"alpha must satisfy 0 < alpha <= 1, got {alpha}")
    return t, g


def caputo_l1(t: np.ndarray, g: np.ndarray, alpha: float) -> np.ndarray:
    """D^a g(t_k), k = 0..N, by the L1 scheme (module docstring). Non-uniform start-up
    nodes (uniform_start) are summed directly, the uniform tail is convolved (FFT for
    long series). More than MAX_NONUNIFORM non-uniform steps raise ValueError."""
    from scipy.signal import fftconvolve

    t, g = _check(t, g, alpha)
    N = t.size
    out = np.zeros(N)
    if N < 2:
        return out
    s = uniform_start(t)
    if s > MAX_NONUNIFORM:
        raise ValueError(f"the t column is not uniform after its first {MAX_NONUNIFORM} steps "
                         f"(last non-uniform step at index {s - 1})")
    dg = np.diff(g)
    dt = np.diff(t)
    # direct part: intervals j < s (start-up), for every target k >= j + 1
    if s > 0:
        slope = dg[:s] / dt[:s]
        tk = t[:, None]
        w = _pow1ma(np.maximum(tk - t[None, :s], 0.0), alpha) - _pow1ma(np.maximum(tk - t[None, 1:s + 1], 0.0), alpha)
        out += w @ slope
    out /= gamma(2.0 - alpha)
    # uniform part: intervals j >= s, targets k >= j + 1
    L = N - 1 - s
    if L > 0:
        b = l1_weights(alpha, dt[-1], L)
        out[s + 1:] += fftconvolve(dg[s:], b)[:L] if L > 64 else np.convolve(dg[s:], b)[:L]
    return out


def caputo_l1_direct(t: np.ndarray, g: np.ndarray, alpha: float) -> np.ndarray:
    """The same L1 sum evaluated term by term (O(N^2)): the reference for caputo_l1."""
    t, g = _check(t, g, alpha)
    out = np.zeros(t.size)
    for k in range(1, t.size):
        acc = 0.0
        for j in range(k):
            slope = (g[j + 1] - g[j]) / (t[j + 1] - t[j])
            acc += slope * (_pow1ma(np.array(t[k] - t[j]), alpha) - _pow1ma(np.array(t[k] - t[j + 1]), alpha))
        out[k] = acc / gamma(2.0 - alpha)
    return out


def l1_error_series(t: np.ndarray, g: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """(k, |D_h g(t_k) - D_2h g(t_k)|) at the nodes where the two differ in construction:
    D_2h is caputo_l1 on the start-up nodes plus every other uniform node, so the
    comparison is made at the uniform nodes t_{s+2}, t_{s+4}, ... (at the start-up nodes
    and at t_s both sums are the same sum, and their difference says nothing)."""
    t, g = _check(t, g, alpha)
    s = uniform_start(t)
    keep = np.concatenate([np.arange(s), np.arange(s, t.size, 2)])
    fine = caputo_l1(t, g, alpha)[keep]
    coarse = caputo_l1(t[keep], g[keep], alpha)
    informative = keep > s
    return keep[informative], np.abs(fine - coarse)[informative]


def l1_error_estimate(t: np.ndarray, g: np.ndarray, alpha: float, mask: np.ndarray | None = None) -> float:
    """max of l1_error_series over the nodes selected by mask (all if None): the size of
    the discretisation error of caputo_l1 there. NaN if no compared node is selected."""
    k, err = l1_error_series(t, g, alpha)
    if mask is not None:
        err = err[np.asarray(mask, dtype=bool)[k]]
    return float(np.max(err)) if err.size else math.nan

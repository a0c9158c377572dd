"""Metrics of one closed-loop run, as pure functions on sampled arrays.

One definition for the paper's study (fogen/study/metrics.py) and for
robustness sweeps (fogen/sweep/). With samples (t_k, y_k), k = 0..K, of one run:

    last_quarter(t)             mask of t_k >= t_0 + 3/4 (t_K - t_0)
    max_abs(y, mask)            max_k |y_k| over the mask
    total_variation_rate(t, u)  TV(u)/s = sum_k |u_{k+1} - u_k| / (t_K - t_0)
    rolling_variation_rate      R_k = sum_{t_k - W < t_j <= t_k} |u_j - u_{j-1}| / W
    first_crossing(t, y, c)     min { t_k : y_k > c }
    ripple(t, y, window)        max_k |y_k - mean of y over the window centred on t_k|

The total variation of the samples is the chattering measure: exact for a
piecewise-monotone signal sampled at its extrema; a control that switches by
Delta at every step h varies by Delta / h per second.
"""

from __future__ import annotations

import math

import numpy as np

RIPPLE_WINDOW = 0.1     # s: the centred moving average that separates a signal's slow part from its ripple


def last_quarter(t: np.ndarray) -> np.ndarray:
    """Boolean mask of the samples in the last quarter of the horizon covered by t:
    t >= t_0 + 0.75 (t_last - t_0)."""
    t = np.asarray(t, dtype=float)
    return t >= t[0] + 0.75 * (t[-1] - t[0])


def max_abs(y: np.ndarray, mask: np.ndarray | None = None) -> float:
    """max |y| over the samples selected by mask (all samples if None); NaN if none."""
    y = np.asarray(y, dtype=float)
    if mask is not None:
        y = y[mask]
    return float(np.max(np.abs(y))) if y.size else math.nan


def total_variation_rate(t: np.ndarray, u: np.ndarray) -> float:
    """Total variation of the samples per second, sum_k |u_{k+1} - u_k| / (t_last - t_first):
    the chattering measure. Exact for a piecewise-monotone signal sampled at its extrema."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if t.size < 2 or t[-1] <= t[0]:
        return math.nan
    return float(np.sum(np.abs(np.diff(u))) / (t[-1] - t[0]))


def rolling_variation_rate(t: np.ndarray, u: np.ndarray, window: float) -> np.ndarray:
    """R_k: the total variation of u over the `window` seconds ending at t_k, divided by
    the window, sum over t_k - window < t_j <= t_k of |u_j - u_{j-1}| / window. In the
    first window fewer seconds are covered, so R_k is a lower bound on the rate there.
    Non-uniform t (the integrator's graded start-up nodes) is fine."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if not window > 0:
        raise ValueError(f"window must be > 0, got {window}")
    variation = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(u)))])   # V_k = TV of u over [t_0, t_k]
    start = np.searchsorted(t, t - window, side="right")                  # first j with t_j > t_k - window
    # the increments |u_j - u_{j-1}| with t_j in (t_k - window, t_k] sum to V_k - V_{j0 - 1}
    before = variation[np.maximum(start - 1, 0)]
    return (variation - before) / window


def first_crossing(t: np.ndarray, y: np.ndarray, threshold: float, after: float = -math.inf) -> float:
    """The first sample time t_k >= after with y_k > threshold; NaN if there is none."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    hit = np.flatnonzero((y > threshold) & (t >= after))
    return float(t[hit[0]]) if hit.size else math.nan


def ripple(t: np.ndarray, y: np.ndarray, window: float = RIPPLE_WINDOW) -> float:
    """Amplitude of the fast part of y: max |y_k - mean of y over the `window` seconds
    centred on t_k|, over the samples whose whole window lies inside the data (uniform t).
    Unlike the total variation per second, it does not grow as the step shrinks."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.size < 3:
        return math.nan
    h = float(t[-1] - t[-2])
    half = max(int(round(0.5 * window / h)), 1)
    w = 2 * half + 1
    if y.size <= w:
        return math.nan
    mean = np.convolve(y, np.ones(w) / w, mode="valid")
    return float(np.max(np.abs(y[half:-half] - mean)))

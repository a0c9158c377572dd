"""The paper's simulation study (section sec:simulation) as `make paper`.

Data flows one way:

    RUNS (data)  --simulate-->  docs/paper/runs/<run>.csv
    CSV files    --read back--> metrics, chaos check, rho analysis, figures
    metrics      -------------> claims table (verdicts from the thresholds below)
    all of it    -------------> docs/paper/README.md   (generated, never typed)

Everything after the simulations is computed from the CSV files on disk, read
back with `fogen.simulation.simulate.read_csv`, never from in-memory arrays, so no figure
and no number can come from stale data. Every PNG records the names and
sha256 of the CSV files it was drawn from (PNG text chunk "Source").

The comparison runs swap only the robust term of the proposed design
(sign(z_n) or arctan(10 z_n) in place of sg(z_n, eps), in u and in the D_hat
law): they are "robust-term variants", not the fuzzy controller of the
paper's reference (docs/method.md#robust-term-variants).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import struct
import sys
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fogen.core.resources import examples_dir

# --- verdict thresholds -----------------------------------------------------------------
# Fixed once from what the paper's words mean, for the scales of its examples; never tuned
# to make a claim hold. Every signal of the study is of order 1: x(0) = [0.5, -0.5] and
# [0.8, -2, 1], |r| <= 1, d of amplitude ~1.5 (Example 1) and ~3.5 (Chua-Hartley).

# "-> 0": a signal has reached 0 when it stays within 0.1 % of that order-1 scale over the
# whole last quarter of the horizon (absolute; z_i, x_i are all of order 1 at the start).
ZERO_TOL = 1e-3
# "a small region near 0" (the arctan variant): not reaching 0, but staying within 10 % of
# the order-1 scale (the reference amplitude is 1).
BAND_MAX = 0.1
# "smooth" vs "chatters", on the total variation of u per second over the last quarter.
# The loop follows signals of at most 1 rad/s (d = sin t + cos t, r = sin 0.5 t); a sinusoid
# of amplitude A at w rad/s varies by 2 A w / pi per second, so 10 per second covers a
# smooth u of amplitude 15 at 1 rad/s. A control that switches by Delta at every step of
# h = 0.01 varies by 100 Delta per second. Above this threshold u chatters.
SMOOTH_TV = 10.0
# "unstable": the uncontrolled state leaves the ball 100 times the size of its initial state.
UNSTABLE_GROWTH = 100.0
# "bounded" (chaos check): the Chua-Hartley attractor lives in |x| < ~10; 1e3 is far outside.
BOUNDED_MAX = 1e3
# "chaotic": two uncontrolled runs CHAOS_DELTA apart separate to the size of the attractor
# (at least CHAOS_SEPARATION, an amplification of 1e7) within the horizon while both stay
# bounded: sensitive dependence on initial conditions. A stable equilibrium or a limit
# cycle does not amplify a perturbation by 1e7.
CHAOS_DELTA = 1e-8
CHAOS_SEPARATION = 0.1

THRESHOLDS = {     # for the README: name -> (value, what it decides)
    "ZERO_TOL": (ZERO_TOL, "a signal '-> 0' when its max |.| over the last quarter is at most this"),
    "BAND_MAX": (BAND_MAX, "a 'small region near 0': max |z1| over the last quarter above ZERO_TOL and at most this"),
    "SMOOTH_TV": (SMOOTH_TV, "u is 'smooth' when its total variation per second over the last quarter is at "
                             "most this, else it 'chatters'"),
    "UNSTABLE_GROWTH": (UNSTABLE_GROWTH, "'unstable': max_t |x(t)| / |x(0)| at least this"),
    "BOUNDED_MAX": (BOUNDED_MAX, "'bounded' in the chaos check: max_t |x(t)| at most this"),
    "CHAOS_DELTA": (CHAOS_DELTA, "initial separation of the two uncontrolled Chua-Hartley runs (on x1)"),
    "CHAOS_SEPARATION": (CHAOS_SEPARATION, "'chaotic': the two runs separate to at least this, both bounded"),
}

HOLDS = "holds"
FAILS = "does not hold"
SOME = "holds only for some settings"
NOT_MEASURED = "not measured"

EXAMPLES = examples_dir()
QUICK_T_END = 2.0          # quick mode: every run is cut to this horizon (tests; verdicts not meaningful)
OUTSIDE_THEOREM_1 = "outside Theorem 1"


# --- the runs ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    """One run of the study. None means: as in the example file."""

    id: str                        # file stem of its CSV
    example: str                   # spec file under examples/
    r: str | None = None           # reference r(t) override (spec expression text)
    robust: str | None = None      # robust term override: sg | sign | atan10
    uncontrolled: bool = False     # u = 0
    t_end: float | None = None     # horizon override
    eps_min: float | None = None   # floor on epsilon (outside Theorem 1)
    a: float | None = None         # epsilon = exp(-a t) override (sweep)
    h: float | None = None         # step override (sweep)
    x0_shift: tuple[float, ...] | None = None   # added to x(0) (chaos check)
    group: str = "paper"           # paper | chaos | sweep | remedy
    label: str = ""

    @property
    def outside_theorem(self) -> bool:
        return bool(self.eps_min)


EX1 = "paper_second_order.yaml"
EX1_TRACK = "paper_second_order_tracking.yaml"
CHUA = "chua_hartley.yaml"
CHUA_T_UNCONTROLLED = 100.0      # our choice (the paper's figure label fig:nx1x2x3nou100_d suggests 100 s)

SWEEP_A = (0.1, 0.5, 1.0, 2.0)
SWEEP_H = (0.01, 0.005)


def _num(v: float) -> str:
    return f"{v:g}".replace(".", "p").replace("-", "m")


EPS_MIN_MORE = (1e-2, 5e-2)     # further eps_min floors of the remedy study (1e-3 is the main one)
REFINE_H = (2e-3, 1e-3)         # smaller steps for the proposed design (h = 0.01 is the example's)

RUNS: tuple[Run, ...] = (
    Run("ex1_uncontrolled", EX1, uncontrolled=True, label="Example 1, no control (u = 0)"),
    Run("ex1_stab", EX1, label="Example 1, stabilisation r = 0, proposed sg(z2, eps)"),
    Run("ex1_track_sg", EX1_TRACK, robust="sg", label="Example 1, tracking r = sin(0.5 t), proposed sg(z2, eps)"),
    Run("ex1_track_sign", EX1_TRACK, robust="sign",
        label="Example 1, tracking r = sin(0.5 t), robust-term variant sign(z2)"),
    Run("ex1_track_atan10", EX1_TRACK, robust="atan10",
        label="Example 1, tracking r = sin(0.5 t), robust-term variant arctan(10 z2)"),
    Run("chua_uncontrolled", CHUA, uncontrolled=True, t_end=CHUA_T_UNCONTROLLED,
        label="Chua-Hartley, no control (u = 0)"),
    Run("chua_uncontrolled_perturbed", CHUA, uncontrolled=True, t_end=CHUA_T_UNCONTROLLED,
        x0_shift=(CHAOS_DELTA, 0.0, 0.0), group="chaos",
        label=f"Chua-Hartley, no control, x1(0) + {CHAOS_DELTA:g} (chaos check)"),
    Run("chua_controlled", CHUA, label="Chua-Hartley, proposed control"),
    *(Run(f"sweep_sg_a{_num(a)}_h{_num(h)}", EX1_TRACK, robust="sg", a=a, h=h, group="sweep",
          label=f"sweep: tracking, proposed sg(z2, eps), a = {a:g}, h = {h:g}")
      for h in SWEEP_H for a in SWEEP_A),
    *(Run(f"sweep_sign_h{_num(h)}", EX1_TRACK, robust="sign", h=h, group="sweep",
          label=f"sweep: tracking, robust-term variant sign(z2), h = {h:g}")
      for h in SWEEP_H),
    Run("ex1_track_sg_epsmin", EX1_TRACK, robust="sg", eps_min=1e-3, group="remedy",
        label=f"Example 1, tracking, sg with eps = max(exp(-a t), 1e-3) ({OUTSIDE_THEOREM_1})"),
    *(Run(f"ex1_track_sg_epsmin_{_num(e)}", EX1_TRACK, robust="sg", eps_min=e, group="remedy",
          label=f"Example 1, tracking, sg with eps = max(exp(-a t), {e:g}) ({OUTSIDE_THEOREM_1})")
      for e in EPS_MIN_MORE),
    # the same design at smaller steps: does the chattering of sg move with h (a discretisation effect)?
    *(Run(f"refine_sg_h{_num(h)}", EX1_TRACK, robust="sg", h=h, group="refine",
          label=f"Example 1, tracking, proposed sg(z2, eps), h = {h:g} (step refinement)")
      for h in REFINE_H),
)

RHO_RUNS = ("ex1_stab", "ex1_track_sg", "chua_controlled")   # runs whose rho_{i-1} is analysed


def run_by_id(run_id: str, runs: Sequence[Run] = RUNS) -> Run:
    for run in runs:
        if run.id == run_id:
            return run
    raise KeyError(run_id)


def _rational(v: float):
    import sympy as sp

    return sp.Rational(repr(float(v)))


def run_spec(run: Run, examples: Path = EXAMPLES):
    """The example's PlantSpec with the run's overrides, validated again
    (fogen.frontend.spec.simulation_overrides: the CLI's rule)."""
    from fogen.frontend.spec import load_spec, simulation_overrides

    spec = load_spec(examples / run.example)
    extra = {}
    if run.eps_min is not None:
        extra["design.eps_min"] = _rational(run.eps_min)
    if run.a is not None:
        extra["design.a"] = _rational(run.a)
    if run.r is not None:
        extra["simulation.r"] = run.r
    if run.x0_shift is not None:
        extra["simulation.x0"] = [x + _rational(s) for x, s in zip(spec.simulation.x0, run.x0_shift, strict=True)]
    return simulation_overrides(spec, t_end=None if run.t_end is None else _rational(run.t_end),
                                h=None if run.h is None else _rational(run.h), robust=run.robust, extra=extra)


def horizon(run: Run, spec, quick: bool) -> float:
    t_end = float(spec.simulation.t_end)
    return min(t_end, QUICK_T_END) if quick else t_end


# --- CSV tables ---------------------------------------------------------------------------

def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """The simulator's own reader (`fogen.simulation.simulate.read_csv`)."""
    from fogen.simulation.simulate import read_csv as reader

    return reader(Path(path))


def sha256_file(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class Table:
    """One run's CSV as read back from disk, with the sha256 of the bytes read."""

    path: Path
    sha256: str
    columns: list[str]
    data: np.ndarray

    @classmethod
    def load(cls, path: Path) -> Table:
        path = Path(path)
        digest = sha256_file(path)
        columns, data = read_csv(path)
        data = np.atleast_2d(np.asarray(data, dtype=float))
        if data.shape[1] != len(columns):
            raise ValueError(f"{path}: {data.shape[1]} values per row for {len(columns)} columns")
        return cls(path, digest, list(columns), data)

    def col(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    @property
    def t(self) -> np.ndarray:
        return self.col("t")

    @property
    def n(self) -> int:
        return sum(1 for c in self.columns if re.fullmatch(r"x\d+", c))

    @property
    def X(self) -> np.ndarray:
        return np.column_stack([self.col(f"x{i}") for i in range(1, self.n + 1)])

    @property
    def est_names(self) -> list[str]:
        """The estimate columns: everything after z_n and alpha_{n-1}."""
        last = f"alpha{self.n - 1}" if self.n > 1 else f"z{self.n}"
        return self.columns[self.columns.index(last) + 1:]

    @property
    def source(self) -> str:
        return f"{self.path.name} sha256={self.sha256}"


# --- metrics (pure functions on arrays) ------------------------------------------------

def last_quarter(t: np.ndarray) -> np.ndarray:
    """Boolean mask of the samples in the last quarter of the horizon covered by t:
    t >= t_0 + 0.75 (t_last - t_0)."""
    t = np.asarray(t, dtype=float)
    return t >= t[0] + 0.75 * (t[-1] - t[0])


def max_abs(y: np.ndarray, mask: np.ndarray | None = None) -> float:
    """max |y| over the samples selected by mask (all samples if None)."""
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


RIPPLE_WINDOW = 0.1     # s: the centred moving average that separates a signal's slow part from its ripple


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


def state_norm(X: np.ndarray) -> np.ndarray:
    """Euclidean norm |x(t_k)| of every row of X (samples x states)."""
    return np.sqrt(np.sum(np.asarray(X, dtype=float) ** 2, axis=1))


def divergence(t: np.ndarray, X: np.ndarray, growth: float = UNSTABLE_GROWTH) -> tuple[float, float | None]:
    """(max_t |x(t)| / |x(0)|, the first t at which |x(t)| >= growth |x(0)| or None).
    A run the simulator stopped early (beyond its divergence bound) ends at its last sample."""
    norm = state_norm(X)
    x0 = max(norm[0], np.finfo(float).tiny)
    ratio = float(np.max(norm) / x0)
    hit = np.flatnonzero(norm >= growth * x0)
    return ratio, (float(np.asarray(t)[hit[0]]) if hit.size else None)


@dataclass(frozen=True)
class ChaosCheck:
    max_separation: float      # max_t |x_a(t) - x_b(t)|
    t_max_separation: float
    initial_separation: float
    max_norm: float            # max over both runs of max_t |x(t)|
    t_end: float               # end of the common horizon
    complete: bool             # both runs reached the same end time

    @property
    def bounded(self) -> bool:
        return bool(np.isfinite(self.max_norm) and self.max_norm <= BOUNDED_MAX and self.complete)

    @property
    def chaotic(self) -> bool:
        return self.bounded and self.max_separation >= CHAOS_SEPARATION


def separation(t_a: np.ndarray, X_a: np.ndarray, t_b: np.ndarray, X_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, |x_a(t) - x_b(t)|) on the nodes of run a within the common horizon; run b is
    linearly interpolated onto them when its nodes differ."""
    t_a, t_b = np.asarray(t_a, float), np.asarray(t_b, float)
    X_a, X_b = np.asarray(X_a, float), np.asarray(X_b, float)
    if t_a.shape == t_b.shape and np.allclose(t_a, t_b, rtol=0, atol=1e-12 * max(1.0, abs(t_a[-1]))):
        return t_a, state_norm(X_a - X_b)
    keep = t_a <= t_b[-1]
    tt = t_a[keep]
    Xb = np.column_stack([np.interp(tt, t_b, X_b[:, j]) for j in range(X_b.shape[1])])
    return tt, state_norm(X_a[keep] - Xb)


def chaos_check(t_a: np.ndarray, X_a: np.ndarray, t_b: np.ndarray, X_b: np.ndarray) -> ChaosCheck:
    """Two uncontrolled runs from initial states CHAOS_DELTA apart: the largest separation
    within their common horizon, and whether both stayed bounded (BOUNDED_MAX) over it."""
    tt, sep = separation(t_a, X_a, t_b, X_b)
    k = int(np.nanargmax(sep))
    norms = np.concatenate([state_norm(X_a), state_norm(X_b)])
    end_a, end_b = float(np.asarray(t_a)[-1]), float(np.asarray(t_b)[-1])
    complete = abs(end_a - end_b) <= 1e-9 * max(1.0, end_a)
    return ChaosCheck(float(sep[k]), float(tt[k]), float(sep[0]), float(np.max(norms)),
                      float(tt[-1]), complete)


def run_metrics(table: Table, planned_t_end: float | None = None) -> dict[str, float | None]:
    """Every metric of one run. `_lq`: over the last quarter of the horizon; the others
    over the whole run. Keys:
        t_last, stopped_early       last sample; 1.0 if it ended before planned_t_end
        z{i}_lq                     max |z_i|                    (last quarter)
        x_lq                        max |x|                      (last quarter)
        x_final                     |x(t_last)|
        z1_trend                    max |z1| last quarter / max |z1| third quarter
        u_sup                       sup |u|                      (whole run)
        u_tv_lq                     total variation of u per second (last quarter)
        u_ripple_lq, zn_ripple_lq   ripple(): amplitude of the fast part of u and z_n (last quarter)
        est_sup_<name>, est_sup     sup |estimate|, and the largest of them (whole run)
        D_final                     D_hat(t_last)
        growth, t_div               divergence(): max |x|/|x(0)| and the time it passed UNSTABLE_GROWTH
    """
    t, X = table.t, table.X
    lq = last_quarter(t)
    third = (t >= t[0] + 0.5 * (t[-1] - t[0])) & ~lq
    m: dict[str, float | None] = {"t_last": float(t[-1])}
    if planned_t_end is not None:
        h_last = float(t[-1] - t[-2]) if t.size > 1 else 0.0
        m["stopped_early"] = float(t[-1] < planned_t_end - 1.5 * h_last - 1e-9)
    for i in range(1, table.n + 1):
        m[f"z{i}_lq"] = max_abs(table.col(f"z{i}"), lq)
    m["x_lq"] = max_abs(state_norm(X), lq)
    m["x_final"] = float(state_norm(X[-1:])[0])
    z1_third = max_abs(table.col("z1"), third)
    m["z1_trend"] = (m["z1_lq"] / z1_third) if z1_third and np.isfinite(z1_third) else None
    u = table.col("u")
    m["u_sup"] = max_abs(u)
    m["u_tv_lq"] = total_variation_rate(t[lq], u[lq])
    m["u_ripple_lq"] = ripple(t[lq], u[lq])
    m["zn_ripple_lq"] = ripple(t[lq], table.col(f"z{table.n}")[lq])
    sups = []
    for name in table.est_names:
        m[f"est_sup_{name}"] = max_abs(table.col(name))
        sups.append(m[f"est_sup_{name}"])
    m["est_sup"] = float(max(sups)) if sups else None
    m["D_final"] = float(table.col("D")[-1]) if "D" in table.columns else None
    m["growth"], m["t_div"] = divergence(t, X)
    return m


# --- Caputo derivative of sampled data (L1 scheme) ------------------------------------

_UNIFORM_RTOL = 1e-6       # a step within this relative distance of the final step counts as uniform
_MAX_NONUNIFORM = 256      # start-up nodes handled by the direct (non-uniform) sum


def uniform_start(t: np.ndarray) -> int:
    """Index s such that t[s:] is uniform (steps equal to the last step within
    _UNIFORM_RTOL) and t[s-1] -> t[s] is not: the fixed-memory integrator records its
    graded start-up substeps in [0, nb h] first, then uniform nodes p h."""
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0:
        return 0
    if np.any(dt <= 0):
        raise ValueError("the t column must be strictly increasing")
    bad = np.flatnonzero(np.abs(dt - dt[-1]) > _UNIFORM_RTOL * dt[-1])
    return int(bad[-1] + 1) if bad.size else 0


def _pow1ma(x: np.ndarray, alpha: float) -> np.ndarray:
    """x^(1 - alpha) for x >= 0 with 0^(1-alpha) = 0 also at alpha = 1 (the kernel's limit)."""
    x = np.asarray(x, dtype=float)
    out = np.zeros_like(x)
    pos = x > 0
    out[pos] = x[pos] ** (1.0 - alpha)
    return out


def caputo_l1(t: np.ndarray, g: np.ndarray, alpha: float) -> np.ndarray:
    """Caputo derivative D^alpha g(t_k) from t_0 of sampled data by the L1 scheme (g
    piecewise linear between samples, integrated exactly against the kernel):

        D^a g(t_k) = 1/Gamma(2-a) sum_{j<k} (g_{j+1}-g_j)/(t_{j+1}-t_j)
                                   [(t_k-t_j)^{1-a} - (t_k-t_{j+1})^{1-a}]

    On a uniform grid this is h^{-a}/Gamma(2-a) sum_j b_{k-j-1} (g_{j+1}-g_j) with
    b_m = (m+1)^{1-a} - m^{1-a}, error O(h^{2-a}) for smooth g; it is evaluated as an FFT
    convolution. Non-uniform start-up nodes (uniform_start) are allowed: their intervals
    are summed directly, the uniform tail is convolved. More than _MAX_NONUNIFORM
    non-uniform steps raise ValueError. D^a g(t_0) = 0 (empty sum). 0 < alpha <= 1."""
    from scipy.signal import fftconvolve
    from scipy.special import gamma

    t = np.asarray(t, dtype=float)
    g = np.asarray(g, dtype=float)
    if t.shape != g.shape or t.ndim != 1:
        raise ValueError("t and g must be 1-D arrays of the same length")
    if not 0 < alpha <= 1:
        raise ValueError(f"alpha must satisfy 0 < alpha <= 1, got {alpha}")
    N = t.size
    out = np.zeros(N)
    if N < 2:
        return out
    s = uniform_start(t)
    if s > _MAX_NONUNIFORM:
        raise ValueError(f"the t column is not uniform after its first {_MAX_NONUNIFORM} steps "
                         f"(last non-uniform step at index {s - 1})")
    dg = np.diff(g)
    dt = np.diff(t)
    # direct part: intervals j < s (start-up), for every target k >= j + 1
    if s > 0:
        slope = dg[:s] / dt[:s]
        tk = t[:, None]
        w = _pow1ma(np.maximum(tk - t[None, :s], 0.0), alpha) - _pow1ma(np.maximum(tk - t[None, 1:s + 1], 0.0), alpha)
        out += w @ slope
    # uniform part: intervals j >= s, targets k >= j + 1
    L = N - 1 - s
    if L > 0:
        h = dt[-1]
        m = np.arange(L, dtype=float)
        b = (m + 1.0) ** (1.0 - alpha) - _pow1ma(m, alpha)
        conv = fftconvolve(dg[s:], b)[:L] if L > 64 else np.convolve(dg[s:], b)[:L]
        out[s + 1:] += conv * h ** (1.0 - alpha) / h       # (h^{1-a} b) / h: slope times kernel
    return out / gamma(2.0 - alpha)


def caputo_l1_direct(t: np.ndarray, g: np.ndarray, alpha: float) -> np.ndarray:
    """The same L1 sum evaluated term by term (O(N^2)): the reference for caputo_l1."""
    from scipy.special import gamma

    t = np.asarray(t, dtype=float)
    g = np.asarray(g, dtype=float)
    out = np.zeros(t.size)
    for k in range(1, t.size):
        acc = 0.0
        for j in range(k):
            slope = (g[j + 1] - g[j]) / (t[j + 1] - t[j])
            acc += slope * (_pow1ma(np.array(t[k] - t[j]), alpha) - _pow1ma(np.array(t[k] - t[j + 1]), alpha))
        out[k] = acc / gamma(2.0 - alpha)
    return out


def l1_error_estimate(t: np.ndarray, g: np.ndarray, alpha: float, mask: np.ndarray | None = None) -> float:
    """max |D_h - D_2h| of caputo_l1 at the common nodes selected by mask, D_2h from the
    start-up nodes plus every other uniform node: the size of the discretisation error."""
    t = np.asarray(t, dtype=float)
    g = np.asarray(g, dtype=float)
    s = uniform_start(t)
    keep = np.concatenate([np.arange(s), np.arange(s, t.size, 2)])
    fine = caputo_l1(t, g, alpha)[keep]
    coarse = caputo_l1(t[keep], g[keep], alpha)
    sel = np.ones(keep.size, bool) if mask is None else np.asarray(mask)[keep]
    sel &= np.arange(keep.size) > 0
    return max_abs(fine - coarse, sel)


# --- the rho analysis ---------------------------------------------------------------------

def chain_rule_exprs(ctrl) -> list:
    """CR_{i-1}, i = 2..n: the paper's chain-rule approximation of D^a alpha_{i-1},
        sum_j (d alpha_{i-1}/d x_j) D^a x_j + sum_j (d alpha_{i-1}/d th_{v,j})' D^a th_{v,j},
    with D^a x_j the plant right-hand side and D^a th_{v,j} the adaptive laws."""
    import sympy as sp

    m = ctrl.model
    offsets = np.concatenate([[0], np.cumsum(m.q)]).astype(int)
    out = []
    for i in range(2, m.n + 1):
        cr = sp.Integer(0)
        for j in range(1, i):
            cr += ctrl.dalpha_dx[(i - 1, j)] * ctrl.plant_rhs[j - 1]
            law = ctrl.adaptive_law[offsets[j - 1]:offsets[j]]
            cr += sum((dk * lk for dk, lk in zip(ctrl.dalpha_dtheta[(i - 1, j)], law, strict=True)), sp.Integer(0))
        out.append(cr)
    return out


@dataclass
class RhoSeries:
    """rho_{i-1}(t) = CR_{i-1}(t) - D^a alpha_{i-1}(t) along one run, with rho_hat_{i-1}."""

    index: int                   # i - 1
    t: np.ndarray
    chain_rule: np.ndarray       # CR_{i-1}
    caputo: np.ndarray           # D^a alpha_{i-1} by the L1 scheme from the sampled alpha_{i-1}
    rho: np.ndarray
    rho_hat: np.ndarray
    l1_error: float              # l1_error_estimate over the last quarter

    def summary(self) -> dict[str, float]:
        lq = last_quarter(self.t)
        after0 = np.arange(self.t.size) > 0
        return {
            "sup_rho": max_abs(self.rho, after0),
            "sup_rho_lq": max_abs(self.rho, lq),
            "sup_chain_rule": max_abs(self.chain_rule, after0),
            "sup_caputo": max_abs(self.caputo, after0),
            "sup_rho_hat": max_abs(self.rho_hat),
            "rho_hat_final": float(self.rho_hat[-1]),
            "covered_lq": float(np.mean(np.abs(self.rho[lq]) <= self.rho_hat[lq])) if lq.any() else math.nan,
            "l1_error_lq": self.l1_error,
        }


def theta_values(sim) -> dict[str, float]:
    """True parameters by symbol name (theta{i}_{k}), from a SimulationSpec."""
    return {f"theta{i}_{k}": float(v) for i, vec in enumerate(sim.theta, start=1) for k, v in enumerate(vec, start=1)}


def rho_analysis(ctrl, theta: dict[str, float], table: Table) -> list[RhoSeries]:
    """rho_{i-1}(t), i = 2..n, along the run in `table`: CR_{i-1} from CasADi functions of
    the derived expressions evaluated at the CSV columns (true theta, the run's u and d),
    D^a alpha_{i-1} by caputo_l1 of the alpha_{i-1} column."""
    from fogen.checks.verify import _numeric

    m = ctrl.model
    if m.n < 2:
        return []
    exprs = chain_rule_exprs(ctrl)
    f, base = _numeric(ctrl, exprs)
    N = table.data.shape[0]
    rows = []
    for b in base:
        if b.name in table.columns:
            rows.append(table.col(b.name))
        elif b.name in theta:
            rows.append(np.full(N, theta[b.name]))
        else:
            raise ValueError(f"{table.path.name}: no column or parameter for {b.name}")
    cr = np.array(f.map(N)(np.vstack(rows))).reshape(len(exprs), N)
    alpha = float(m.alpha)
    lq = last_quarter(table.t)
    out = []
    for i in range(2, m.n + 1):
        a_col = table.col(f"alpha{i - 1}")
        cap = caputo_l1(table.t, a_col, alpha)
        rho = cr[i - 2] - cap
        rho[0] = math.nan          # the L1 sum is empty at t_0
        out.append(RhoSeries(i - 1, table.t, cr[i - 2], cap, rho, table.col(f"rho{i - 1}"),
                             l1_error_estimate(table.t, a_col, alpha, lq)))
    return out


# --- figures ------------------------------------------------------------------------------

@dataclass(frozen=True)
class FigureDef:
    id: str                        # file stem
    paper: str                     # "Fig. 1 (fig:x1x2nou)", "" for figures of our own
    caption: str
    runs: tuple[str, ...]          # CSV files it is drawn from
    draw: Callable                 # draw(fig, tables: dict[run_id, Table], ctx) -> None


@dataclass(frozen=True)
class FigureOut:
    fig: FigureDef
    path: Path
    source: str                    # the PNG's "Source" text


PROPOSED = "proposed sg(z2, eps)"
VARIANT = {"sign": "robust-term variant sign(z2)", "atan10": "robust-term variant arctan(10 z2)"}


def _time_plot(fig, tables, series, ylabel="", logy=False, symlog=False):
    ax = fig.add_subplot()
    for run_id, column, label, style in series:
        tab = tables[run_id]
        ax.plot(tab.t, tab.col(column), style, lw=1, label=label)
    ax.set(xlabel="t [s]", ylabel=ylabel)
    if symlog:
        ax.set_yscale("symlog", linthresh=1.0)
    if logy:
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return ax


def _draw_states(run_id, symlog=False):
    def draw(fig, tables, ctx):
        tab = tables[run_id]
        _time_plot(fig, tables, [(run_id, f"x{i}", f"$x_{i}$", "-") for i in range(1, tab.n + 1)],
                   symlog=symlog)
    return draw


def _draw_columns(run_id, cols, labels, ylabel=""):
    def draw(fig, tables, ctx):
        _time_plot(fig, tables, [(run_id, c, lab, "-") for c, lab in zip(cols, labels)], ylabel)
    return draw


def _draw_estimates(run_id, names):
    def draw(fig, tables, ctx):
        tab = tables[run_id]
        cols = [c for c in tab.est_names if any(c.startswith(p) for p in names)]
        _time_plot(fig, tables, [(run_id, c, _est_label(c), "-") for c in cols])
    return draw


def _est_label(name: str) -> str:
    """theta_v2_1 -> $\\hat\\theta_{v,2}[1]$ (the estimate layout of fogen.design.model)."""
    m = re.fullmatch(r"theta_v(\d+)_(\d+)", name)
    return rf"$\hat\theta_{{v,{m.group(1)}}}[{m.group(2)}]$" if m else name


def _draw_compare(column, variant, ylabel):
    def draw(fig, tables, ctx):
        _time_plot(fig, tables, [("ex1_track_sg", column, PROPOSED, "-"),
                                 (f"ex1_track_{variant}", column, VARIANT[variant], "-")], ylabel)
        fig.axes[0].lines[1].set_alpha(0.7)
    return draw


def _draw_phase(run_id):
    def draw(fig, tables, ctx):
        tab = tables[run_id]
        ax = fig.add_subplot(projection="3d")
        X = tab.X
        ax.plot(X[:, 0], X[:, 1], X[:, 2], lw=0.6)
        ax.scatter([X[0, 0]], [X[0, 1]], [X[0, 2]], color="green", s=40, label="initial state x(0)", depthshade=False)
        ax.scatter([0], [0], [0], color="red", s=40, label="origin", depthshade=False)
        ax.set(xlabel="$x_1$", ylabel="$x_2$", zlabel="$x_3$")
        ax.legend(fontsize="small")
    return draw


def _draw_rho(run_id):
    def draw(fig, tables, ctx):
        ctrl, theta = ctx["ctrl"][run_id]
        series = rho_analysis(ctrl, theta, tables[run_id])
        axes = fig.subplots(len(series), 2, squeeze=False)
        for row, s in zip(axes, series):
            k = s.index
            lq = last_quarter(s.t)
            for ax, sel, title in ((row[0], slice(None), "whole run"), (row[1], lq, "last quarter")):
                ax.plot(s.t[sel], s.rho[sel], lw=0.8, label=rf"$\rho_{k}$ = CR $- D^\alpha\alpha_{k}$")
                ax.plot(s.t[sel], s.rho_hat[sel], lw=1.2, label=rf"$\hat\rho_{k}$")
                ax.set(xlabel="t [s]", title=f"{title}")
                ax.grid(alpha=0.3)
            row[0].set_yscale("symlog", linthresh=1e-2)
            row[0].legend(fontsize="small")
    return draw


def _draw_chaos(fig, tables, ctx):
    a, b = tables["chua_uncontrolled"], tables["chua_uncontrolled_perturbed"]
    tt, sep = separation(a.t, a.X, b.t, b.X)
    ax = fig.add_subplot()
    ax.semilogy(tt, np.maximum(sep, 1e-300), lw=1, label="|x_a(t) - x_b(t)|")
    ax.axhline(CHAOS_SEPARATION, color="k", ls="--", lw=0.8, label=f"CHAOS_SEPARATION = {CHAOS_SEPARATION:g}")
    ax.set(xlabel="t [s]", ylabel="separation")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")


def sweep_rows(tables: dict[str, Table], runs: Sequence[Run] = RUNS) -> list[dict]:
    """One row per sweep run present in `tables`: robust, a, h, TV/s of u and max |z1|,
    max |z2| (last quarter)."""
    rows = []
    for run in runs:
        if run.group != "sweep" or run.id not in tables:
            continue
        tab = tables[run.id]
        lq = last_quarter(tab.t)
        rows.append(dict(id=run.id, robust=run.robust or "sg", a=run.a, h=run.h,
                         u_tv_lq=total_variation_rate(tab.t[lq], tab.col("u")[lq]),
                         z1_lq=max_abs(tab.col("z1"), lq), z2_lq=max_abs(tab.col("z2"), lq)))
    return rows


def _draw_sweep(fig, tables, ctx):
    rows = sweep_rows(tables, ctx.get("runs", RUNS))
    axes = fig.subplots(1, 2)
    for ax, key, thr, name in ((axes[0], "u_tv_lq", SMOOTH_TV, "total variation of u per second"),
                               (axes[1], "z1_lq", ZERO_TOL, "max |z1|")):
        for h in sorted({r["h"] for r in rows}):
            sg = sorted((r for r in rows if r["h"] == h and r["robust"] == "sg"), key=lambda r: r["a"])
            if sg:
                ax.plot([r["a"] for r in sg], [max(r[key], 1e-300) for r in sg], "o-", label=f"{PROPOSED}, h = {h:g}")
            for r in rows:
                if r["h"] == h and r["robust"] == "sign":
                    ax.axhline(max(r[key], 1e-300), ls=":", lw=1, color=ax.lines[-1].get_color() if sg else None,
                               label=f"{VARIANT['sign']}, h = {h:g}")
        ax.axhline(thr, color="k", ls="--", lw=0.8, label=f"threshold {thr:g}")
        ax.set(xscale="log", yscale="log", xlabel="a  (eps = exp(-a t))", title=f"{name} (last quarter)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize="x-small")


def _draw_epsmin(fig, tables, ctx):
    axes = fig.subplots(2, 1, sharex=True)
    for ax, col in zip(axes, ("u", "z1")):
        for run_id, label in (("ex1_track_sg", PROPOSED), ("ex1_track_sg_epsmin", f"eps_min = 1e-3 ({OUTSIDE_THEOREM_1})")):
            tab = tables[run_id]
            ax.plot(tab.t, tab.col(col), lw=0.8, label=label)
        ax.set(ylabel=col)
        ax.grid(alpha=0.3)
    axes[-1].set(xlabel="t [s]")
    axes[0].legend(fontsize="small")


FIGURES: tuple[FigureDef, ...] = (
    FigureDef("fig01_x1x2nou", "Fig. 1 (fig:x1x2nou)", "The state variables of the uncontrolled system "
              "(Example 1, u = 0); symmetric-log axis.", ("ex1_uncontrolled",), _draw_states("ex1_uncontrolled", symlog=True)),
    FigureDef("fig02_yz2_d", "Fig. 2 (fig:yz2_d)", "The system output y = x1 = z1 and virtual error z2 "
              "(stabilisation, r = 0).", ("ex1_stab",),
              _draw_columns("ex1_stab", ("z1", "z2"), ("$y = x_1 = z_1$", "$z_2$"))),
    FigureDef("fig03_thetas_d", "Fig. 3 (fig:thetas_d)", "The estimates theta_hat_{v,1} and theta_hat_{v,2} "
              "(stabilisation).", ("ex1_stab",), _draw_estimates("ex1_stab", ("theta_v",))),
    FigureDef("fig04_Dsrhos_d", "Fig. 4 (fig:Dsrhos_d)", "The estimates D_hat and rho_hat_1 (stabilisation).",
              ("ex1_stab",), _draw_columns("ex1_stab", ("D", "rho1"), (r"$\hat D$", r"$\hat\rho_1$"))),
    FigureDef("fig05_u_d", "Fig. 5 (fig:u_d)", "The control input u (stabilisation).", ("ex1_stab",),
              _draw_columns("ex1_stab", ("u",), ("$u$",), "u")),
    FigureDef("fig06_comu", "Fig. 6 (fig:comu)", f"The control input u: {PROPOSED} vs the {VARIANT['sign']} "
              "(tracking r = sin(0.5 t)).", ("ex1_track_sg", "ex1_track_sign"), _draw_compare("u", "sign", "u")),
    FigureDef("fig07_comz1", "Fig. 7 (fig:comz1)", f"The tracking error z1: {PROPOSED} vs the {VARIANT['sign']}.",
              ("ex1_track_sg", "ex1_track_sign"), _draw_compare("z1", "sign", "$z_1$")),
    FigureDef("fig08_comz2", "Fig. 8 (fig:comz2)", f"The virtual error z2: {PROPOSED} vs the {VARIANT['sign']}.",
              ("ex1_track_sg", "ex1_track_sign"), _draw_compare("z2", "sign", "$z_2$")),
    FigureDef("fig09_ncomu", "Fig. 9 (fig:ncomu)", f"The control input u: {PROPOSED} vs the {VARIANT['atan10']}.",
              ("ex1_track_sg", "ex1_track_atan10"), _draw_compare("u", "atan10", "u")),
    FigureDef("fig10_ncomz1", "Fig. 10 (fig:ncomz1)", f"The tracking error z1: {PROPOSED} vs the {VARIANT['atan10']}.",
              ("ex1_track_sg", "ex1_track_atan10"), _draw_compare("z1", "atan10", "$z_1$")),
    FigureDef("fig11_ncomz2", "Fig. 11 (fig:ncomz2)", f"The virtual error z2: {PROPOSED} vs the {VARIANT['atan10']}.",
              ("ex1_track_sg", "ex1_track_atan10"), _draw_compare("z2", "atan10", "$z_2$")),
    FigureDef("fig12_nx1x2x3nou100_d", "Fig. 12 (fig:nx1x2x3nou100_d)", "The state variables of the uncontrolled "
              "Chua-Hartley system, green dot: initial condition, red dot: the origin.", ("chua_uncontrolled",),
              _draw_phase("chua_uncontrolled")),
    FigureDef("fig13_nx1x2x3u_d", "Fig. 13 (fig:nx1x2x3u_d)", "The state variables of Chua-Hartley under the "
              "proposed control, green dot: initial condition, red dot: the origin.", ("chua_controlled",),
              _draw_phase("chua_controlled")),
    FigureDef("fig14_nz2z3_d", "Fig. 14 (fig:nz2z3_d)", "The virtual errors z2 and z3 (Chua-Hartley).",
              ("chua_controlled",), _draw_columns("chua_controlled", ("z2", "z3"), ("$z_2$", "$z_3$"))),
    FigureDef("fig15_nu_d", "Fig. 15 (fig:nu_d)", "The control input u of Chua-Hartley.", ("chua_controlled",),
              _draw_columns("chua_controlled", ("u",), ("$u$",), "u")),
    *(FigureDef(f"rho_{run_id}", "", f"rho_(i-1)(t) = CR_(i-1)(t) - D^a alpha_(i-1)(t) (chain-rule "
                f"approximation minus the L1 Caputo derivative of the sampled alpha_(i-1)) and rho_hat_(i-1)(t), "
                f"run {run_id}.", (run_id,), _draw_rho(run_id))
      for run_id in RHO_RUNS),
    FigureDef("chaos_separation", "", f"Chaos check: separation of two uncontrolled Chua-Hartley runs from x(0) "
              f"and x(0) + [{CHAOS_DELTA:g}, 0, 0].", ("chua_uncontrolled", "chua_uncontrolled_perturbed"), _draw_chaos),
    FigureDef("sweep", "", "Chattering sweep (tracking): total variation of u per second and max |z1| over the "
              "last quarter against a (eps = exp(-a t)) for h = 0.01 and 0.005; dotted: the sign variant.",
              tuple(r.id for r in RUNS if r.group == "sweep"), _draw_sweep),
    FigureDef("epsmin_remedy", "", f"The eps_min = 1e-3 remedy ({OUTSIDE_THEOREM_1}): u and z1 against the "
              "proposed sg with eps = exp(-a t) (tracking).", ("ex1_track_sg", "ex1_track_sg_epsmin"), _draw_epsmin),
)


def draw_figure(fig_def: FigureDef, csv_paths: dict[str, Path], out_path: Path, ctx: dict | None = None) -> FigureOut:
    """Read the figure's CSV files back from disk, draw it, and save a PNG whose text
    chunk "Source" names every CSV with its sha256."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tables = {run_id: Table.load(csv_paths[run_id]) for run_id in fig_def.runs if run_id in csv_paths}
    missing = [r for r in fig_def.runs if r not in tables]
    if missing and fig_def.id != "sweep":
        raise ValueError(f"{fig_def.id}: no CSV for {', '.join(missing)}")
    source = "; ".join(tab.source for tab in tables.values())
    big = fig_def.id.startswith(("rho_", "sweep", "epsmin"))
    fig = plt.figure(figsize=(11, 6.5) if big else (8, 5))
    try:
        fig_def.draw(fig, tables, ctx or {})
        fig.suptitle(_wrap(fig_def.paper + ("  " if fig_def.paper else "") + fig_def.caption,
                           140 if big else 100), fontsize=9)
        fig.tight_layout()
        out_path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out_path, dpi=100, metadata={"Source": source, "Title": fig_def.caption,
                                                  "Software": "fogen paper (matplotlib)"})
    finally:
        plt.close(fig)
    return FigureOut(fig_def, out_path, source)


def _wrap(text: str, width: int = 110) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def png_text(path: Path) -> dict[str, str]:
    """The tEXt / zTXt / iTXt chunks of a PNG file (raises ValueError if it is not a PNG)."""
    raw = Path(path).read_bytes()
    if raw[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path} is not a PNG file")
    out, pos = {}, 8
    while pos + 8 <= len(raw):
        length, kind = struct.unpack(">I4s", raw[pos:pos + 8])
        body = raw[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"tEXt":
            key, _, value = body.partition(b"\0")
            out[key.decode("latin-1")] = value.decode("latin-1")
        elif kind == b"zTXt":
            key, _, rest = body.partition(b"\0")
            out[key.decode("latin-1")] = zlib.decompress(rest[1:]).decode("latin-1")
        elif kind == b"iTXt":
            key, _, rest = body.partition(b"\0")
            flag, rest = rest[0], rest[2:]
            _lang, _, rest = rest.partition(b"\0")
            _tkey, _, text = rest.partition(b"\0")
            out[key.decode("latin-1")] = (zlib.decompress(text) if flag else text).decode("utf-8")
        elif kind == b"IEND":
            break
    return out


def parse_source(text: str) -> dict[str, str]:
    """'a.csv sha256=HEX; b.csv sha256=HEX' -> {'a.csv': HEX, 'b.csv': HEX}."""
    out = {}
    for part in filter(None, (p.strip() for p in text.split(";"))):
        name, _, digest = part.partition(" sha256=")
        out[name] = digest
    return out


# --- claims ---------------------------------------------------------------------------

@dataclass(frozen=True)
class ClaimRow:
    number: int
    claim: str
    metric: str
    value: str
    verdict: str


def _combine(results: list[bool]) -> str:
    if not results:
        return NOT_MEASURED
    if all(results):
        return HOLDS
    return SOME if any(results) else FAILS


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.3g}"


def _have(metrics: dict, *keys: str) -> bool:
    return all(k in metrics and metrics[k] is not None for k in keys)


def claims_table(metrics: dict[str, dict], runs: Sequence[Run] = RUNS) -> list[ClaimRow]:
    """One row per claim of the paper's section 5, verdicts from the thresholds at the
    top of this module applied to the run metrics (run id -> run_metrics(), and for
    chua_uncontrolled the chaos_* entries added by the study)."""
    rows = []
    present = {r.id: r for r in runs if r.id in metrics}

    # (1) the uncontrolled Example 1 plant is unstable
    m = metrics.get("ex1_uncontrolled")
    if m and _have(m, "growth"):
        ok = m["growth"] >= UNSTABLE_GROWTH
        value = (f"max |x|/|x(0)| = {_fmt(m['growth'])}" + (f", |x| passed {UNSTABLE_GROWTH:g} |x(0)| at t = "
                 f"{_fmt(m['t_div'])}" if m.get("t_div") is not None else "")
                 + (f", run stopped (diverged) at t = {_fmt(m['t_last'])}" if m.get("stopped_early") else ""))
        verdict = HOLDS if ok else FAILS
    else:
        value, verdict = "run missing", NOT_MEASURED
    rows.append(ClaimRow(1, "Without control (u = 0) the Example 1 plant is unstable",
                         f"max_t |x(t)| / |x(0)| >= UNSTABLE_GROWTH = {UNSTABLE_GROWTH:g}", value, verdict))

    # (2) z1, z2 -> 0 under the proposed control, stabilisation and tracking
    parts, results = [], []
    for run_id, name in (("ex1_stab", "stabilisation"), ("ex1_track_sg", "tracking")):
        m = metrics.get(run_id)
        if m and _have(m, "z1_lq", "z2_lq"):
            ok = m["z1_lq"] <= ZERO_TOL and m["z2_lq"] <= ZERO_TOL
            results.append(ok)
            parts.append(f"{name}: max|z1| = {_fmt(m['z1_lq'])}, max|z2| = {_fmt(m['z2_lq'])} "
                         f"({'-> 0' if ok else 'not -> 0'})")
    rows.append(ClaimRow(2, "Under the proposed control z1 and z2 -> 0 (stabilisation r = 0 and tracking "
                            "r = sin(0.5 t))",
                         f"max |z1|, max |z2| over the last quarter <= ZERO_TOL = {ZERO_TOL:g}",
                         "; ".join(parts) or "runs missing", _combine(results)))

    # (3) the proposed u is smooth: main runs and the sweep
    parts, results = [], []
    for run_id in ("ex1_stab", "ex1_track_sg", *(r.id for r in present.values()
                                                  if r.group == "sweep" and (r.robust or "sg") == "sg")):
        m = metrics.get(run_id)
        if m and _have(m, "u_tv_lq"):
            ok = m["u_tv_lq"] <= SMOOTH_TV
            results.append(ok)
            run = present.get(run_id)
            where = (f"a = {run.a:g}, h = {run.h:g}" if run is not None and run.group == "sweep" else run_id)
            parts.append(f"{where}: {_fmt(m['u_tv_lq'])}/s ({'smooth' if ok else 'chatters'})")
    rows.append(ClaimRow(3, "The proposed control u is smooth (no chattering)",
                         f"total variation of u per second over the last quarter <= SMOOTH_TV = {SMOOTH_TV:g} "
                         "(main runs and the (a, h) sweep)", "; ".join(parts) or "runs missing", _combine(results)))

    # (4) the sign variant chatters and its z1 does not reach 0: at every h of the sweep
    parts, results = [], []
    sign_runs = ["ex1_track_sign", *(r.id for r in present.values() if r.group == "sweep" and r.robust == "sign")]
    for run_id in sign_runs:
        m = metrics.get(run_id)
        if m and _have(m, "u_tv_lq", "z1_lq"):
            chatters, z1_off = m["u_tv_lq"] > SMOOTH_TV, m["z1_lq"] > ZERO_TOL
            results.append(chatters and z1_off)
            run = present.get(run_id)
            where = f"h = {run.h:g}" if run is not None and run.h is not None else run_id
            parts.append(f"{where}: TV {_fmt(m['u_tv_lq'])}/s ({'chatters' if chatters else 'smooth'}), "
                         f"max|z1| = {_fmt(m['z1_lq'])} ({'not -> 0' if z1_off else '-> 0'})")
    rows.append(ClaimRow(4, "The sign robust-term variant chatters and its z1 does not reach 0",
                         f"TV of u per second > SMOOTH_TV = {SMOOTH_TV:g} and max |z1| > ZERO_TOL = {ZERO_TOL:g} "
                         "over the last quarter (h = 0.01 and 0.005)", "; ".join(parts) or "runs missing",
                         _combine(results)))

    # (5) the arctan variant is smooth but stalls in a band around 0
    m = metrics.get("ex1_track_atan10")
    if m and _have(m, "u_tv_lq", "z1_lq"):
        smooth = m["u_tv_lq"] <= SMOOTH_TV
        band = ZERO_TOL < m["z1_lq"] <= BAND_MAX
        value = (f"TV {_fmt(m['u_tv_lq'])}/s ({'smooth' if smooth else 'chatters'}), max|z1| = {_fmt(m['z1_lq'])} "
                 f"({'in the band' if band else ('-> 0' if m['z1_lq'] <= ZERO_TOL else 'beyond the band')}), "
                 f"max|z2| = {_fmt(m.get('z2_lq'))}")
        verdict = HOLDS if smooth and band else FAILS
    else:
        value, verdict = "run missing", NOT_MEASURED
    rows.append(ClaimRow(5, "The arctan(10.) robust-term variant gives a smooth u, but z1 only reaches a small "
                            "region near 0",
                         f"TV of u per second <= SMOOTH_TV and ZERO_TOL < max |z1| <= BAND_MAX = {BAND_MAX:g} "
                         "over the last quarter", value, verdict))

    # (6) Chua-Hartley is chaotic without control
    m = metrics.get("chua_uncontrolled")
    if m and _have(m, "chaos_max_separation", "chaos_max_norm"):
        bounded = bool(m["chaos_bounded"])
        ok = bounded and m["chaos_max_separation"] >= CHAOS_SEPARATION
        value = (f"max separation {_fmt(m['chaos_max_separation'])} at t = {_fmt(m['chaos_t_max_separation'])} "
                 f"from {_fmt(m['chaos_initial_separation'])}; max |x| = {_fmt(m['chaos_max_norm'])} "
                 f"({'bounded' if bounded else 'not bounded'})")
        verdict = HOLDS if ok else FAILS
    else:
        value, verdict = "runs missing", NOT_MEASURED
    rows.append(ClaimRow(6, "The Chua-Hartley system is chaotic without control",
                         f"two uncontrolled runs {CHAOS_DELTA:g} apart: max separation >= CHAOS_SEPARATION = "
                         f"{CHAOS_SEPARATION:g}, both with max |x| <= BOUNDED_MAX = {BOUNDED_MAX:g}", value, verdict))

    # (7) and driven to the origin with it
    m = metrics.get("chua_controlled")
    if m and _have(m, "x_lq", "z2_lq", "z3_lq"):
        ok = max(m["x_lq"], m["z2_lq"], m["z3_lq"]) <= ZERO_TOL
        value = (f"max|x| = {_fmt(m['x_lq'])}, max|z2| = {_fmt(m['z2_lq'])}, max|z3| = {_fmt(m['z3_lq'])}, "
                 f"final |x| = {_fmt(m['x_final'])}")
        verdict = HOLDS if ok else FAILS
    else:
        value, verdict = "run missing", NOT_MEASURED
    rows.append(ClaimRow(7, "The proposed control drives Chua-Hartley to the origin (x, z2, z3 -> 0)",
                         f"max |x|, max |z2|, max |z3| over the last quarter <= ZERO_TOL = {ZERO_TOL:g}",
                         value, verdict))
    return rows


# --- the study ------------------------------------------------------------------------

@dataclass
class RunOutcome:
    run: Run
    csv: Path | None
    planned_t_end: float | None = None
    stopped: str | None = None
    wall_time: float = 0.0
    notes: list[str] = field(default_factory=list)
    error: str | None = None


@dataclass
class StudyResult:
    out_dir: Path
    quick: bool
    runs: tuple[Run, ...]
    outcomes: dict[str, RunOutcome]
    metrics: dict[str, dict]
    claims: list[ClaimRow]
    sweep: list[dict]
    rho: dict[str, list[dict]]          # run id -> one summary per rho_{i-1}
    chaos: ChaosCheck | None
    figures: list[FigureOut]
    readme: Path | None = None
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def _prepare(run: Run):
    """(spec with overrides, derived controller)."""
    from fogen.design.derive import derive
    from fogen.design.model import build_model

    spec = run_spec(run)
    return spec, derive(build_model(spec))


def run_study(out_dir: Path = Path("docs/paper"), quick: bool = False, runs: Sequence[Run] | None = None,
              progress: bool = True) -> StudyResult:
    """Simulate every run (fogen.simulation.simulate.simulate on the emitted C), write one CSV per run
    under out_dir/runs, then analyse(): metrics, figures, claims, README.md. quick cuts
    every horizon to QUICK_T_END (for tests: the verdicts are then not meaningful).
    A run that fails is recorded (README and StudyResult.problems); the others go on."""
    from fogen.codegen.emit import emit
    from fogen.simulation.simulate import simulate, write_csv

    out_dir = Path(out_dir)
    runs = tuple(RUNS if runs is None else runs)
    outcomes: dict[str, RunOutcome] = {}
    builds: dict = {}
    for k, run in enumerate(runs, start=1):
        print(f"fogen paper: [{k}/{len(runs)}] {run.id}: {run.label} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            spec = run_spec(run)
            if spec not in builds:
                from fogen.design.derive import derive
                from fogen.design.model import build_model

                ctrl = derive(build_model(spec))
                builds[spec] = (ctrl, emit(ctrl))
            ctrl, code = builds[spec]
            t_end = horizon(run, spec, quick)
            res = simulate(ctrl, code, t_end=t_end, uncontrolled=run.uncontrolled, progress=progress)
            path = write_csv(res, out_dir / "runs" / f"{run.id}.csv")
            outcomes[run.id] = RunOutcome(run, path, t_end, res.stopped, time.perf_counter() - t0,
                                          [n for n in [res.dr_method, *res.notes] if n])
            print(f"fogen paper:     {res.summary()}", file=sys.stderr, flush=True)
        except Exception as exc:          # one failed run must not lose the others; reported below
            outcomes[run.id] = RunOutcome(run, None, error=f"{type(exc).__name__}: {exc}")
            print(f"fogen paper:     FAILED: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
    return analyse(out_dir, runs, quick=quick, outcomes=outcomes)


def analyse(out_dir: Path, runs: Sequence[Run] = RUNS, quick: bool = False,
            outcomes: dict[str, RunOutcome] | None = None) -> StudyResult:
    """Everything after the simulations, from the CSV files in out_dir/runs: metrics,
    chaos check, rho analysis, figures (out_dir/figures), claims, metrics.json, README.md.
    Runs without a CSV are reported as missing."""
    out_dir = Path(out_dir)
    runs = tuple(runs)
    csv_dir, fig_dir = out_dir / "runs", out_dir / "figures"
    outcomes = dict(outcomes or {})
    problems: list[str] = []
    csv_paths: dict[str, Path] = {}
    for run in runs:
        path = csv_dir / f"{run.id}.csv"
        out = outcomes.get(run.id)
        if out is not None and out.error:
            problems.append(f"{run.id}: {out.error}")
        elif path.exists():
            csv_paths[run.id] = path
            if out is None:
                outcomes[run.id] = RunOutcome(run, path)
        else:
            problems.append(f"{run.id}: no CSV ({path})")
            outcomes.setdefault(run.id, RunOutcome(run, None, error="no CSV"))

    tables = {run_id: Table.load(p) for run_id, p in csv_paths.items()}
    metrics = {}
    for run_id, tab in tables.items():
        planned = outcomes[run_id].planned_t_end
        metrics[run_id] = run_metrics(tab, planned)
        if outcomes[run_id].stopped:
            metrics[run_id]["stopped_early"] = 1.0

    chaos = None
    if "chua_uncontrolled" in tables and "chua_uncontrolled_perturbed" in tables:
        a, b = tables["chua_uncontrolled"], tables["chua_uncontrolled_perturbed"]
        chaos = chaos_check(a.t, a.X, b.t, b.X)
        metrics["chua_uncontrolled"].update(
            chaos_max_separation=chaos.max_separation, chaos_t_max_separation=chaos.t_max_separation,
            chaos_initial_separation=chaos.initial_separation, chaos_max_norm=chaos.max_norm,
            chaos_bounded=float(chaos.bounded))

    ctrls = {}
    rho: dict[str, list[dict]] = {}
    for run_id in RHO_RUNS:
        if run_id not in tables:
            continue
        try:
            spec, ctrl = _prepare(run_by_id(run_id, runs))
            ctrls[run_id] = (ctrl, theta_values(spec.simulation))
            rho[run_id] = [s.summary() | {"index": s.index} for s in rho_analysis(ctrl, ctrls[run_id][1], tables[run_id])]
        except Exception as exc:          # reported, the rest of the study goes on
            problems.append(f"rho analysis of {run_id}: {type(exc).__name__}: {exc}")

    figures = []
    ctx = {"ctrl": ctrls, "runs": runs}
    for fig_def in FIGURES:
        have = [r in csv_paths for r in fig_def.runs]
        if not (any(have) if fig_def.id == "sweep" else all(have)):
            continue                      # its runs are missing: reported above
        if fig_def.id.startswith("rho_") and fig_def.runs[0] not in ctrls:
            continue
        try:
            figures.append(draw_figure(fig_def, csv_paths, fig_dir / f"{fig_def.id}.png", ctx))
        except Exception as exc:          # reported, the other figures go on
            problems.append(f"figure {fig_def.id}: {type(exc).__name__}: {exc}")

    study = StudyResult(out_dir, quick, runs, outcomes, metrics, claims_table(metrics, runs),
                        sweep_rows(tables, runs), rho, chaos, figures, problems=problems)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "metrics.json").write_text(json.dumps(
        {"quick": quick, "thresholds": {k: v for k, (v, _) in THRESHOLDS.items()}, "metrics": metrics,
         "rho": rho, "claims": [dataclasses.asdict(c) for c in study.claims]}, indent=1, sort_keys=True,
        default=_json_default) + "\n")
    study.readme = out_dir / "README.md"
    study.readme.write_text(render_readme(study))
    return study


def _json_default(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(type(v))


# --- README ---------------------------------------------------------------------------

_METRIC_COLUMNS = (("z1_lq", "max abs z1 (LQ)"), ("z2_lq", "max abs z2 (LQ)"), ("z3_lq", "max abs z3 (LQ)"),
                   ("x_lq", "max abs x (LQ)"), ("x_final", "final abs x"), ("u_sup", "sup abs u"),
                   ("u_tv_lq", "TV(u)/s (LQ)"), ("est_sup", "sup abs estimate"), ("D_final", "final D_hat"),
                   ("growth", "max abs x / abs x(0)"), ("t_last", "t_last"))


def _md_row(cells) -> str:
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def _overrides(run: Run) -> str:
    parts = []
    for key in ("r", "robust", "t_end", "eps_min", "a", "h", "x0_shift"):
        v = getattr(run, key)
        if v is not None:
            parts.append(f"{key} = {v if not isinstance(v, float) else f'{v:g}'}")
    if run.uncontrolled:
        parts.append("u = 0")
    return ", ".join(parts) or "-"


def render_readme(study: StudyResult) -> str:
    """docs/paper/README.md from the study: claims, runs, metrics, sweep, rho, chaos,
    figures and the claims not confirmed. Generated; never edit by hand."""
    L: list[str] = []
    add = L.append
    add("# The paper's simulation study, reproduced")
    add("")
    add("Generated by `fogen paper` (`make paper`) from the CSV files in `runs/`; do not edit by hand. "
        "Every number below is computed from those files, every figure is drawn from them and records "
        "the name and sha256 of its CSV files in its PNG metadata (text chunk `Source`). The CSV files "
        "themselves (tens of MB) are not committed: `make paper` writes them again in about a minute.")
    add("")
    if study.quick:
        add(f"**Quick mode**: every horizon cut to {QUICK_T_END:g} s. The verdicts below are NOT meaningful.")
        add("")
    if study.problems:
        add("**Problems in this study run:**")
        add("")
        L.extend(f"- {p}" for p in study.problems)
        add("")
    add("The comparison runs swap only the robust term of the proposed design (sign(z2) or arctan(10 z2) "
        "in place of sg(z2, eps), in u and in the D_hat law). They are *robust-term variants* of the "
        "proposed design, not the fuzzy controller of the paper's reference, whose approximators the paper "
        "does not give.")
    add("")

    add("## Claims of section 5")
    add("")
    add(_md_row(["#", "claim", "metric", "measured", "verdict"]))
    add(_md_row(["---"] * 5))
    for c in study.claims:
        add(_md_row([c.number, c.claim, c.metric, c.value, f"**{c.verdict}**"]))
    add("")
    add("Thresholds (constants at the top of `fogen/paper.py`, fixed from what the words mean, not tuned):")
    add("")
    for name, (value, meaning) in THRESHOLDS.items():
        add(f"- `{name}` = {value:g}: {meaning}")
    add("")
    add("LQ: over the last quarter of the horizon. TV(u)/s: sum of abs(u[k+1] - u[k]) over the samples, "
        "divided by the time they span (the chattering measure).")
    add("")

    add("## Where we differ from the paper")
    add("")
    differ = [c for c in study.claims if c.verdict != HOLDS]
    if differ:
        for c in differ:
            add(f"- Claim {c.number}, \"{c.claim}\": **{c.verdict}**. Measured: {c.value}. Test: {c.metric}.")
    else:
        add("Every claim holds by the thresholds above.")
    add("")
    add("Settings the paper does not give (a, x(0) of Example 1, initial estimates, step, horizon) are the "
        "example files' own choices, stated in `examples/*.yaml`; the Chua-Hartley runs without control use "
        f"a horizon of {CHUA_T_UNCONTROLLED:g} s (our choice).")
    add("")

    add("## Runs")
    add("")
    add(_md_row(["run", "what", "example", "overrides", "CSV", "status"]))
    add(_md_row(["---"] * 6))
    for run in study.runs:
        out = study.outcomes.get(run.id)
        csv = f"[runs/{run.id}.csv](runs/{run.id}.csv)" if out and out.csv else "-"
        if out is None or out.error:
            status = f"FAILED: {out.error if out else 'not run'}"
        else:
            status = (f"stopped: {out.stopped}" if out.stopped else "complete") + (
                f" ({out.wall_time:.1f} s)" if out.wall_time else "")
        add(_md_row([run.id, run.label, run.example, _overrides(run), csv, status]))
    add("")

    add("## Metrics of every run")
    add("")
    add(_md_row(["run"] + [h for _, h in _METRIC_COLUMNS]))
    add(_md_row(["---"] * (1 + len(_METRIC_COLUMNS))))
    for run in study.runs:
        m = study.metrics.get(run.id)
        if m is None:
            continue
        add(_md_row([run.id] + [_fmt(m.get(k)) for k, _ in _METRIC_COLUMNS]))
    add("")
    add("Boundedness, sup abs of every estimate over the whole run:")
    add("")
    for run in study.runs:
        m = study.metrics.get(run.id)
        if m is None or run.uncontrolled:
            continue
        sups = ", ".join(f"{k.removeprefix('est_sup_')} {_fmt(v)}" for k, v in m.items()
                         if k.startswith("est_sup_"))
        add(f"- {run.id}: {sups}")
    add("")

    add("## Chattering sweep (tracking, r = sin(0.5 t))")
    add("")
    add("eps(t) = exp(-a t) tends to 0, so sg(z2, eps) tends to sign(z2): at a finite step the proposed "
        "control starts to chatter once eps falls well below abs(z2) (docs/method.md#chattering).")
    add("")
    add(_md_row(["robust term", "a", "h", "TV(u)/s (LQ)", "max abs z1 (LQ)", "max abs z2 (LQ)", "u", "z1"]))
    add(_md_row(["---"] * 8))
    for r in study.sweep:
        add(_md_row([PROPOSED if r["robust"] == "sg" else VARIANT.get(r["robust"], r["robust"]),
                     "-" if r["a"] is None else f"{r['a']:g}", f"{r['h']:g}", _fmt(r["u_tv_lq"]), _fmt(r["z1_lq"]),
                     _fmt(r["z2_lq"]), "smooth" if r["u_tv_lq"] <= SMOOTH_TV else "chatters",
                     "-> 0" if r["z1_lq"] <= ZERO_TOL else "not -> 0"]))
    add("")
    add(f"### The eps_min remedy ({OUTSIDE_THEOREM_1}) and step refinement")
    add("")
    add("eps = max(exp(-a t), eps_min) bounds the gain of sg(z2, eps) near z2 = 0 by D_hat / eps_min; it "
        f"gives practical, not asymptotic, tracking and lies **{OUTSIDE_THEOREM_1}**. The step-refinement "
        "runs keep the paper's eps = exp(-a t) and only shrink h: if the chattering of the proposed "
        "control is a discretisation effect (the fixed-step loop cannot follow a gain D_hat / eps that "
        "grows without bound), it must start later, or not within the horizon, at smaller h.")
    add("")
    add(f"Ripple: max abs(y - its centred {RIPPLE_WINDOW:g} s moving average) over the last quarter, the "
        "amplitude of the fast part, which (unlike TV per second) does not grow as h shrinks.")
    add("")
    add(_md_row(["run", "eps_min", "h", "TV(u)/s (LQ)", "u ripple (LQ)", "z2 ripple (LQ)", "max abs z1 (LQ)",
                 "max abs z2 (LQ)", "final D_hat", "u"]))
    add(_md_row(["---"] * 10))
    for run in study.runs:
        if run.group not in ("remedy", "refine") and run.id != "ex1_track_sg":
            continue
        m = study.metrics.get(run.id)
        if not m:
            add(_md_row([run.id, "-", "-", "not measured (run missing)", "", "", "", "", "", ""]))
            continue
        add(_md_row([run.id, f"{run.eps_min:g}" if run.eps_min else "0 (the paper)",
                     f"{run.h:g}" if run.h else "example's", _fmt(m["u_tv_lq"]), _fmt(m["u_ripple_lq"]),
                     _fmt(m["zn_ripple_lq"]), _fmt(m["z1_lq"]), _fmt(m["z2_lq"]), _fmt(m["D_final"]),
                     "smooth" if m["u_tv_lq"] <= SMOOTH_TV else "chatters"]))
    add("")

    add("## The approximation error rho")
    add("")
    add("The design replaces D^a alpha_(i-1) by its chain-rule value CR_(i-1) = sum_j (d alpha_(i-1)/d x_j) "
        "D^a x_j + sum_j (d alpha_(i-1)/d theta_hat_(v,j))' D^a theta_hat_(v,j), with rho_(i-1) = CR_(i-1) "
        "- D^a alpha_(i-1) the error that rho_hat_(i-1) compensates. Along each run CR is evaluated from the "
        "CSV columns (CasADi functions of the derived expressions, plant right-hand side with the true "
        "theta, the adaptive laws); D^a alpha_(i-1) is the L1 Caputo derivative of the sampled alpha_(i-1) "
        "(error O(h^(2-a)) for smooth data; the graded start-up nodes are summed directly, the uniform "
        "rest by FFT convolution). 'L1 error' is max abs(D_h - D_2h) over the last quarter, the size of "
        "the discretisation error. Near t = 0 alpha is not smooth and the L1 value is less accurate.")
    add("")
    add(_md_row(["run", "rho", "sup abs rho", "sup abs rho (LQ)", "sup abs CR", "sup abs D^a alpha",
                 "sup rho_hat", "final rho_hat", "LQ fraction with abs rho <= rho_hat", "L1 error (LQ)"]))
    add(_md_row(["---"] * 10))
    for run_id, series in study.rho.items():
        for s in series:
            add(_md_row([run_id, f"rho_{s['index']}", _fmt(s["sup_rho"]), _fmt(s["sup_rho_lq"]),
                         _fmt(s["sup_chain_rule"]), _fmt(s["sup_caputo"]), _fmt(s["sup_rho_hat"]),
                         _fmt(s["rho_hat_final"]), _fmt(s["covered_lq"]), _fmt(s["l1_error_lq"])]))
    if not study.rho:
        add("| (no run analysed) |" + " |" * 9)
    add("")

    add("## Chaos check")
    add("")
    if study.chaos is not None:
        c = study.chaos
        add(f"Two uncontrolled Chua-Hartley runs from x(0) and x(0) + [{CHAOS_DELTA:g}, 0, 0]: max separation "
            f"{_fmt(c.max_separation)} at t = {_fmt(c.t_max_separation)} (horizon {_fmt(c.t_end)} s), max abs x "
            f"{_fmt(c.max_norm)}: {'bounded' if c.bounded else 'NOT bounded'}, "
            f"{'chaotic' if c.chaotic else 'NOT chaotic'} by the thresholds.")
    else:
        add("Not measured (runs missing).")
    add("")

    add("## Figures")
    add("")
    for f in study.figures:
        rel = f.path.relative_to(study.out_dir) if f.path.is_relative_to(study.out_dir) else f.path
        title = f.fig.paper or "(not in the paper)"
        add(f"### {title}: {f.fig.id}")
        add("")
        add(f.fig.caption)
        add("")
        add(f"![{f.fig.id}]({rel.as_posix()})")
        add("")
        add("Source: " + ", ".join(f"`{name}` (sha256 {digest[:12]}...)"
                                   for name, digest in parse_source(f.source).items()))
        add("")
    return "\n".join(L).rstrip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m fogen.study.paper", description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", default="docs/paper")
    p.add_argument("--quick", action="store_true", help=f"cut every horizon to {QUICK_T_END:g} s")
    args = p.parse_args(argv)
    study = run_study(Path(args.output), quick=args.quick)
    for c in study.claims:
        print(f"claim {c.number}: {c.verdict}: {c.value}")
    print(f"fogen paper: wrote {study.readme}")
    return 0 if study.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

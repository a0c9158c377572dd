"""Per-run metrics of the study, from the CSV tables.

The generic measures (last_quarter, max_abs, total_variation_rate, ripple) are the
ones of fogen.simulation.metrics, shared with `fogen sweep`. Here: what the study
measures on one run (run_metrics), the divergence of an uncontrolled run, the chaos
check on two runs, and the rows of the chattering sweep.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fogen.simulation.metrics import (
    RIPPLE_WINDOW, last_quarter, max_abs, ripple, rolling_variation_rate, total_variation_rate,
)
from fogen.study.runs import RUNS, Run
from fogen.study.tables import Table
from fogen.study.thresholds import BOUNDED_MAX, CHAOS_SEPARATION, UNSTABLE_GROWTH

__all__ = ["RIPPLE_WINDOW", "ChaosCheck", "chaos_check", "chaos_metrics", "divergence", "last_quarter", "max_abs",
           "ripple", "run_metrics", "separation", "state_norm", "sweep_rows", "total_variation_rate"]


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


def chaos_metrics(check: ChaosCheck) -> dict[str, float]:
    """The chaos_* entries the study adds to the metrics of chua_uncontrolled."""
    return dict(chaos_max_separation=check.max_separation, chaos_t_max_separation=check.t_max_separation,
                chaos_initial_separation=check.initial_separation, chaos_max_norm=check.max_norm,
                chaos_bounded=float(check.bounded))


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


ONSET_WINDOW = 1.0      # s: the trailing window of the measured chattering onset


def _rolling_extremes(u: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(max, min) of u[start[k] .. k] for every k (start[k] <= k): a sparse table of maxima and
    minima over power-of-two blocks, two overlapping blocks per query."""
    n = u.size
    tops, bots = [u], [u]
    width = 1
    while 2 * width <= n:
        tops.append(np.maximum(tops[-1][:-width], tops[-1][width:]))
        bots.append(np.minimum(bots[-1][:-width], bots[-1][width:]))
        width *= 2
    k = np.arange(n)
    length = k - start + 1
    level = np.floor(np.log2(length)).astype(int)
    hi, lo = np.empty(n), np.empty(n)
    for j in np.unique(level):
        sel = level == j
        a, b = start[sel], k[sel] - (1 << j) + 1
        hi[sel] = np.maximum(tops[j][a], tops[j][b])
        lo[sel] = np.minimum(bots[j][a], bots[j][b])
    return hi, lo


def chattering_onset(t: np.ndarray, u: np.ndarray, h: float, window: float = ONSET_WINDOW) -> float | None:
    """The measured onset of sustained chattering: the first t_k >= t_0 + window from which on the
    run warnings' chattering test (fogen.simulation.diagnostics.chatter_threshold, there over the
    last quarter) holds on the trailing window (t_k - window, t_k] at every sample to the end of
    the run: TV(u)/s over the window above CHATTER_FRACTION R / h, R the range of u over the
    window, at least CHATTER_RANGE_FLOOR times its sup |u| (a transient that calms down again is
    not an onset). None if the test does not hold at the end."""
    from fogen.simulation.diagnostics import CHATTER_FRACTION, CHATTER_RANGE_FLOOR

    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    rate = rolling_variation_rate(t, u, window)
    # the samples the window's increments touch: u_{j0 - 1} .. u_k, t_{j0} the first > t_k - window
    start = np.maximum(np.searchsorted(t, t - window, side="right") - 1, 0)
    hi, lo = _rolling_extremes(u, start)
    spread = np.maximum(hi - lo, CHATTER_RANGE_FLOOR * np.maximum(np.abs(hi), np.abs(lo)))
    chatters = (spread > 0) & (rate > CHATTER_FRACTION * spread / h)
    eligible = t >= t[0] + window
    calm = np.flatnonzero(eligible & ~chatters)
    last_eligible = np.flatnonzero(eligible)
    if last_eligible.size == 0 or not chatters[last_eligible[-1]]:
        return None
    start_k = calm[-1] + 1 if calm.size else last_eligible[0]
    return float(t[start_k])


def sampled_rows(tables: dict[str, Table], metrics: dict[str, dict], runs: Sequence[Run] = RUNS) -> list[dict]:
    """The paper's design run sampled (group 'sampled'): measured chattering onset
    (chattering_onset: the run warnings' test on a trailing window) and divergence time, and the predicted onset t* = ln((lambda* - k0 h^a)/(D_hat h^a))/a
    (fogen.fractional.stability.onset_time, lambda* = min(lambda*_ZOH, lambda*_PECE),
    k0 = c_1 + ... + c_n) for D_hat = 1 (the convention of fogen verify's sampled-data
    check) and for the measured D_hat at the measured onset."""
    from fogen.fractional.stability import onset_time, sampled_limit
    from fogen.study.runs import run_spec

    rows = []
    for run in runs:
        if run.group != "sampled" or run.id not in tables:
            continue
        tab, m = tables[run.id], metrics[run.id]
        spec = run_spec(run)
        alpha, h, a = float(spec.alpha), float(spec.simulation.h), float(spec.design.a)
        k0 = float(sum(spec.design.c))
        onset = chattering_onset(tab.t, tab.col("u"), h)
        D_onset = float(np.interp(onset, tab.t, tab.col("D"))) if onset is not None else None
        rows.append(dict(id=run.id, h=h, alpha=alpha, a=a, k0=k0, lambda_star=sampled_limit(alpha),
                         onset=onset, D_at_onset=D_onset,
                         t_star_D1=onset_time(alpha, h, 1.0, a, k0),
                         t_star_D_onset=onset_time(alpha, h, D_onset, a, k0) if D_onset else None,
                         diverged_at=m["t_last"] if m.get("stopped_early") else None, t_last=m["t_last"]))
    return rows


def deployable_rows(metrics: dict[str, dict], runs: Sequence[Run] = RUNS) -> list[dict]:
    """One row per deployable-variant run present: TV(u)/s and max |z1| over the last
    quarter, sup |u|, final D_hat, sup D_hat and the time the run diverged (if it did)."""
    rows = []
    for run in runs:
        m = metrics.get(run.id)
        if run.group != "deployable" or m is None:
            continue
        rows.append(dict(id=run.id, variant=run.variant, h=run.h, mode=run.mode, t_end=run.t_end,
                         u_tv_lq=m["u_tv_lq"], z1_lq=m["z1_lq"], u_sup=m["u_sup"], D_final=m["D_final"],
                         D_sup=m.get("est_sup_D"), diverged_at=m["t_last"] if m.get("stopped_early") else None))
    return rows

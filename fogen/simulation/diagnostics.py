"""What a finished run should tell its reader besides its figures: the warnings of
`fogen simulate` (summary line, --json, sidecar) and of the API's Result.

    chattering        TV(u)/s over the last quarter > CHATTER_FRACTION R / h, R the range of u over
                      the last quarter: u moves, on average, by more than CHATTER_FRACTION of that
                      range at every sample (a period-2 alternation moves by all of it)
    estimate_bound    D_hat at D_max for more than ESTIMATE_BOUND_FRACTION of the run
    diverged          the run stopped (|x| beyond the bound or a non-finite value)
    out_of_region     <name>_step returned OUT_OF_REGION (count, first t)
    saturated         |u| at the actuator's u_max at some samples (fraction of the time, first t)

The thresholds and the measured runs they separate: docs/method.md#run-warnings (the numbers:
benchmarks/study_noise.py, docs/noise.md). A warning never changes the exit status.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fogen.simulation import metrics as M

CHATTER_FRACTION = 0.05          # TV(u) per sample over the last quarter, as a fraction of u's range there
CHATTER_RANGE_FLOOR = 1e-3       # the range counts as at least this fraction of sup |u|
ESTIMATE_BOUND_FRACTION = 0.25   # D_hat at D_max for more than this fraction of the run
_AT_BOUND = 1e-9                 # relative: a value within this of its bound is at it


@dataclass(frozen=True)
class RunWarning:
    kind: str                    # chattering | estimate_bound | diverged | out_of_region | saturated
    message: str                 # one line
    value: float | None = None   # the measured figure (TV(u)/s, a time fraction, a count)
    threshold: float | None = None
    first_t: float | None = None

    def record(self) -> dict:
        return {"kind": self.kind, "message": self.message, "value": self.value, "threshold": self.threshold,
                "first_t": self.first_t}


def run_warnings(res, model, manifest, gains: np.ndarray | None = None) -> list[RunWarning]:
    """The warnings of one SimulationResult of `model`'s controller (gains: a runtime-gain
    build's vector, for the D_max in use)."""
    t, u = res.t, res.column("u")
    out: list[RunWarning] = []
    if len(t) < 2:
        return out
    if res.stopped:
        out.append(RunWarning("diverged", f"the run stopped: {res.stopped}", first_t=float(t[-1])))
    else:
        out.extend(_chattering(t, u, res.h))
    d_max = _d_max(model, manifest, gains)
    if d_max is not None and "D" in res.columns:
        out.extend(_at_bound(t, res.column("D"), d_max))
    value = manifest.status.get("OUT_OF_REGION") if manifest is not None else None
    if value is not None and res.status is not None:
        at_samples = res.status if res.logged == "samples" else res.status[::res.substeps or 1]
        sample_t = t if res.logged == "samples" else t[::res.substeps or 1]
        hits = np.flatnonzero(at_samples == value)
        if hits.size:
            out.append(RunWarning(
                "out_of_region", f"{hits.size} samples outside the operating region (OUT_OF_REGION: estimates "
                f"frozen there) from t = {sample_t[hits[0]]:.6g}", value=float(hits.size),
                first_t=float(sample_t[hits[0]])))
    if model.u_max is not None:
        out.extend(_saturated(t, u, float(model.u_max)))
    return out


def chatter_threshold(t: np.ndarray, u: np.ndarray, h: float) -> tuple[float, float, float]:
    """(TV(u)/s over the last quarter, its threshold CHATTER_FRACTION R / h, R): R is the range of u
    over the last quarter, at least CHATTER_RANGE_FLOOR sup|u| (rounding-level jitter of a u that
    has settled is not chattering)."""
    lq = M.last_quarter(t)
    tv = M.total_variation_rate(t[lq], u[lq])
    spread = max(float(np.ptp(u[lq])), CHATTER_RANGE_FLOOR * M.max_abs(u))
    return tv, CHATTER_FRACTION * spread / h, spread


def _chattering(t: np.ndarray, u: np.ndarray, h: float) -> list[RunWarning]:
    tv, threshold, spread = chatter_threshold(t, u, h)
    if not (spread > 0 and tv > threshold):
        return []
    return [RunWarning("chattering", f"u chatters: TV(u)/s = {tv:.4g} over the last quarter, above "
                       f"{CHATTER_FRACTION:g} x its range there ({spread:.4g}) per sample h = {h:g}: "
                       f"{threshold:.4g}/s", value=tv, threshold=threshold)]


def _d_max(model, manifest, gains) -> float | None:
    if model.D_max is None:
        return None
    slots = {g.name: g.index for g in manifest.gains} if manifest is not None else {}
    if gains is not None and "D_max" in slots:
        return float(gains[slots["D_max"]])
    return float(model.constant().D_max)


def _time_fraction(t: np.ndarray, mask: np.ndarray) -> float:
    """The fraction of [t_0, t_last] spent where mask holds (each row stands for the interval it starts)."""
    dt = np.diff(t)
    return float(np.sum(dt[mask[:-1]]) / (t[-1] - t[0]))


def _at_bound(t: np.ndarray, D: np.ndarray, d_max: float) -> list[RunWarning]:
    at = D >= d_max * (1 - _AT_BOUND)
    fraction = _time_fraction(t, at)
    if not fraction > ESTIMATE_BOUND_FRACTION:
        return []
    first = float(t[np.flatnonzero(at)[0]])
    return [RunWarning("estimate_bound", f"D_hat at its bound D_max = {d_max:g} for {100 * fraction:.3g} % of the "
                       f"run (from t = {first:.6g}): its law would take it further (the disturbance, measurement "
                       "noise or the boundary layer's residual keep it growing)", value=fraction,
                       threshold=ESTIMATE_BOUND_FRACTION, first_t=first)]


def _saturated(t: np.ndarray, u: np.ndarray, u_max: float) -> list[RunWarning]:
    at = np.abs(u) >= u_max * (1 - _AT_BOUND)
    if not at.any():
        return []
    fraction = _time_fraction(t, at)
    first = float(t[np.flatnonzero(at)[0]])
    return [RunWarning("saturated", f"|u| at u_max = {u_max:g} for {100 * fraction:.3g} % of the run (from "
                       f"t = {first:.6g})", value=fraction, first_t=first)]

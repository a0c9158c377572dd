"""The claims of the paper's section 5, and their verdicts from the run metrics.

Each claim is one function of the metrics (run id -> fogen.study.metrics.run_metrics(),
and for chua_uncontrolled the chaos_* entries), applying the constants of
fogen.study.thresholds; claims_table() is all of them in order. A claim whose runs
are missing is "not measured"; a claim tested on several runs or settings holds,
does not hold, or "holds only for some settings".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from fogen.study.runs import RUNS, Run
from fogen.study.thresholds import (
    BAND_MAX, BOUNDED_MAX, CHAOS_DELTA, CHAOS_SEPARATION, GOAL_TV, GOAL_Z1, SMOOTH_TV, UNSTABLE_GROWTH, ZERO_TOL,
)

HOLDS = "holds"
FAILS = "does not hold"
SOME = "holds only for some settings"
NOT_MEASURED = "not measured"
# continuous time (the implicit reference) against the discretised loop (the emitted PECE)
NOT_CONTINUOUS = "does not hold in continuous time"
NOT_SURVIVING = "holds in continuous time, does not survive the discretisation"
BOTH = "holds in continuous time and discretised"


@dataclass(frozen=True)
class ClaimRow:
    number: int
    claim: str
    metric: str
    value: str
    verdict: str
    continuous: str = ""      # for claims with implicit-reference runs: NOT_CONTINUOUS | NOT_SURVIVING | BOTH | ...


def split(discretised: str, continuous: str) -> str:
    """Where a claim fails: in continuous time (the implicit reference), or only in the
    discretised loop."""
    if continuous == NOT_MEASURED:
        return "continuous time not measured"
    if continuous == FAILS:
        return NOT_CONTINUOUS
    if continuous == SOME:
        return "holds in continuous time only for some settings"
    return BOTH if discretised == HOLDS else NOT_SURVIVING


def _reached(m: dict) -> str:
    return f" (run ended at t = {fmt_time(m['t_last'])})" if m.get("stopped_early") else ""


def fmt(v) -> str:
    """A number as the study prints it: 3 significant digits, '-' for None."""
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.3g}"


def fmt_time(v) -> str:
    """A time as the study prints it: 6 significant digits (as the runs' status lines), '-' for None."""
    if v is None:
        return "-"
    return f"{v:.6g}"


def _combine(results: list[bool]) -> str:
    if not results:
        return NOT_MEASURED
    if all(results):
        return HOLDS
    return SOME if any(results) else FAILS


def _have(metrics: dict, *keys: str) -> bool:
    return all(k in metrics and metrics[k] is not None for k in keys)


def claim_unstable(metrics: dict, present: dict[str, Run]) -> ClaimRow:
    """(1) the uncontrolled Example 1 plant is unstable."""
    m = metrics.get("ex1_uncontrolled")
    if m and _have(m, "growth"):
        ok = m["growth"] >= UNSTABLE_GROWTH
        value = (f"max |x|/|x(0)| = {fmt(m['growth'])}" + (f", |x| passed {UNSTABLE_GROWTH:g} |x(0)| at t = "
                 f"{fmt(m['t_div'])}" if m.get("t_div") is not None else "")
                 + (f", run stopped (diverged) at t = {fmt_time(m['t_last'])}" if m.get("stopped_early") else ""))
        verdict = HOLDS if ok else FAILS
    else:
        value, verdict = "run missing", NOT_MEASURED
    return ClaimRow(1, "Without control (u = 0) the Example 1 plant is unstable",
                    f"max_t |x(t)| / |x(0)| >= UNSTABLE_GROWTH = {UNSTABLE_GROWTH:g}", value, verdict)


def claim_errors_vanish(metrics: dict, present: dict[str, Run]) -> ClaimRow:
    """(2) z1, z2 -> 0 under the proposed control, stabilisation and tracking: on the emitted
    PECE (the verdict) and in continuous time (the implicit reference)."""
    verdicts, parts = [], []
    for suffix, where in (("", ""), ("_implicit", "continuous time (implicit reference): ")):
        results, these = [], []
        for run_id, name in ((f"ex1_stab{suffix}", "stabilisation"), (f"ex1_track_sg{suffix}", "tracking")):
            m = metrics.get(run_id)
            if m and _have(m, "z1_lq", "z2_lq"):
                ok = m["z1_lq"] <= ZERO_TOL and m["z2_lq"] <= ZERO_TOL and not m.get("stopped_early")
                results.append(ok)
                these.append(f"{name}: max|z1| = {fmt(m['z1_lq'])}, max|z2| = {fmt(m['z2_lq'])} "
                             f"({'-> 0' if ok else 'not -> 0'}){_reached(m)}")
        verdicts.append(_combine(results))
        if these:
            parts.append(where + "; ".join(these))
    return ClaimRow(2, "Under the proposed control z1 and z2 -> 0 (stabilisation r = 0 and tracking "
                       "r = sin(0.5 t))",
                    f"max |z1|, max |z2| over the last quarter <= ZERO_TOL = {ZERO_TOL:g}",
                    "; ".join(parts) or "runs missing", verdicts[0], split(*verdicts))


def claim_smooth_control(metrics: dict, present: dict[str, Run]) -> ClaimRow:
    """(3) the proposed u is smooth: main runs and the sweep (the verdict), and the
    continuous-time reference runs."""
    parts, results = [], []
    for run_id in ("ex1_stab", "ex1_track_sg", *(r.id for r in present.values()
                                                  if r.group == "sweep" and (r.robust or "sg") == "sg")):
        m = metrics.get(run_id)
        if m and _have(m, "u_tv_lq"):
            ok = m["u_tv_lq"] <= SMOOTH_TV
            results.append(ok)
            run = present.get(run_id)
            where = (f"a = {run.a:g}, h = {run.h:g}" if run is not None and run.group == "sweep" else run_id)
            parts.append(f"{where}: {fmt(m['u_tv_lq'])}/s ({'smooth' if ok else 'chatters'})")
    cont, these = [], []
    for run_id in ("ex1_stab_implicit", "ex1_track_sg_implicit"):
        m = metrics.get(run_id)
        if m and _have(m, "u_tv_lq"):
            ok = m["u_tv_lq"] <= SMOOTH_TV and not m.get("stopped_early")
            cont.append(ok)
            these.append(f"{run_id}: {fmt(m['u_tv_lq'])}/s ({'smooth' if ok else 'chatters'}){_reached(m)}")
    if these:
        parts.append("continuous time (implicit reference): " + "; ".join(these))
    verdict = _combine(results)
    return ClaimRow(3, "The proposed control u is smooth (no chattering)",
                    f"total variation of u per second over the last quarter <= SMOOTH_TV = {SMOOTH_TV:g} "
                    "(main runs and the (a, h) sweep)", "; ".join(parts) or "runs missing", verdict,
                    split(verdict, _combine(cont)))


def claim_sign_chatters(metrics: dict, present: dict[str, Run]) -> ClaimRow:
    """(4) the sign variant chatters and its z1 does not reach 0: at every h of the sweep."""
    parts, results = [], []
    sign_runs = ["ex1_track_sign", *(r.id for r in present.values() if r.group == "sweep" and r.robust == "sign")]
    for run_id in sign_runs:
        m = metrics.get(run_id)
        if m and _have(m, "u_tv_lq", "z1_lq"):
            chatters, z1_off = m["u_tv_lq"] > SMOOTH_TV, m["z1_lq"] > ZERO_TOL
            results.append(chatters and z1_off)
            run = present.get(run_id)
            where = f"h = {run.h:g}" if run is not None and run.h is not None else run_id
            parts.append(f"{where}: TV {fmt(m['u_tv_lq'])}/s ({'chatters' if chatters else 'smooth'}), "
                         f"max|z1| = {fmt(m['z1_lq'])} ({'not -> 0' if z1_off else '-> 0'})")
    return ClaimRow(4, "The sign robust-term variant chatters and its z1 does not reach 0",
                    f"TV of u per second > SMOOTH_TV = {SMOOTH_TV:g} and max |z1| > ZERO_TOL = {ZERO_TOL:g} "
                    "over the last quarter (h = 0.01 and 0.005)", "; ".join(parts) or "runs missing",
                    _combine(results))


def claim_arctan_band(metrics: dict, present: dict[str, Run]) -> ClaimRow:
    """(5) the arctan variant is smooth but stalls in a band around 0."""
    m = metrics.get("ex1_track_atan10")
    if m and _have(m, "u_tv_lq", "z1_lq"):
        smooth = m["u_tv_lq"] <= SMOOTH_TV
        band = ZERO_TOL < m["z1_lq"] <= BAND_MAX
        value = (f"TV {fmt(m['u_tv_lq'])}/s ({'smooth' if smooth else 'chatters'}), max|z1| = {fmt(m['z1_lq'])} "
                 f"({'in the band' if band else ('-> 0' if m['z1_lq'] <= ZERO_TOL else 'beyond the band')}), "
                 f"max|z2| = {fmt(m.get('z2_lq'))}")
        verdict = HOLDS if smooth and band else FAILS
    else:
        value, verdict = "run missing", NOT_MEASURED
    return ClaimRow(5, "The arctan(10.) robust-term variant gives a smooth u, but z1 only reaches a small "
                       "region near 0",
                    f"TV of u per second <= SMOOTH_TV and ZERO_TOL < max |z1| <= BAND_MAX = {BAND_MAX:g} "
                    "over the last quarter", value, verdict)


def claim_chaotic(metrics: dict, present: dict[str, Run]) -> ClaimRow:
    """(6) Chua-Hartley is chaotic without control."""
    m = metrics.get("chua_uncontrolled")
    if m and _have(m, "chaos_max_separation", "chaos_max_norm"):
        bounded = bool(m["chaos_bounded"])
        ok = bounded and m["chaos_max_separation"] >= CHAOS_SEPARATION
        value = (f"max separation {fmt(m['chaos_max_separation'])} at t = {fmt(m['chaos_t_max_separation'])} "
                 f"from {fmt(m['chaos_initial_separation'])}; max |x| = {fmt(m['chaos_max_norm'])} "
                 f"({'bounded' if bounded else 'not bounded'})")
        verdict = HOLDS if ok else FAILS
    else:
        value, verdict = "runs missing", NOT_MEASURED
    return ClaimRow(6, "The Chua-Hartley system is chaotic without control",
                    f"two uncontrolled runs {CHAOS_DELTA:g} apart: max separation >= CHAOS_SEPARATION = "
                    f"{CHAOS_SEPARATION:g}, both with max |x| <= BOUNDED_MAX = {BOUNDED_MAX:g}", value, verdict)


def claim_chua_origin(metrics: dict, present: dict[str, Run]) -> ClaimRow:
    """(7) and the proposed control drives it to the origin: the example's horizon and 100 s
    on the emitted PECE (the verdict), 100 s in continuous time (the implicit reference)."""
    verdicts, parts = [], []
    for ids, where in ((("chua_controlled", "chua_controlled_100"), ""),
                       (("chua_controlled_implicit",), "continuous time (implicit reference): ")):
        results, these = [], []
        for run_id in ids:
            m = metrics.get(run_id)
            if m and _have(m, "x_lq", "z2_lq", "z3_lq"):
                ok = max(m["x_lq"], m["z2_lq"], m["z3_lq"]) <= ZERO_TOL and not m.get("stopped_early")
                results.append(ok)
                these.append(f"{fmt(m['t_last'])} s: max|x| = {fmt(m['x_lq'])}, max|z2| = {fmt(m['z2_lq'])}, "
                             f"max|z3| = {fmt(m['z3_lq'])}, final |x| = {fmt(m['x_final'])}{_reached(m)}")
        verdicts.append(_combine(results))
        if these:
            parts.append(where + "; ".join(these))
    return ClaimRow(7, "The proposed control drives Chua-Hartley to the origin (x, z2, z3 -> 0)",
                    f"max |x|, max |z2|, max |z3| over the last quarter <= ZERO_TOL = {ZERO_TOL:g} (a run "
                    "that ended early does not hold)", "; ".join(parts) or "run missing", verdicts[0], split(*verdicts))


CLAIMS = (claim_unstable, claim_errors_vanish, claim_smooth_control, claim_sign_chatters, claim_arctan_band,
          claim_chaotic, claim_chua_origin)


def claims_table(metrics: dict[str, dict], runs: Sequence[Run] = RUNS) -> list[ClaimRow]:
    """One row per claim of the paper's section 5 (CLAIMS, in order), verdicts from the
    thresholds applied to the run metrics of the runs present in `metrics`."""
    present = {r.id: r for r in runs if r.id in metrics}
    return [claim(metrics, present) for claim in CLAIMS]


#: the deployable design's goals: (what, run id, test); "short": TV and z1 at 40 s, "long": bounded
GOALS = (
    ("Example 1 tracking, preset sampled, h = 0.01, sampled, 40 s", "dep_layer_cap_h0p01_sampled_T40", "short"),
    ("Example 1 tracking, preset sampled, h = 0.001, sampled, 40 s", "dep_layer_cap_h0p001_sampled_T40", "short"),
    ("Chua-Hartley, preset sampled, h = 0.01, sampled, 40 s", "goal_chua_sampled_h0p01_T40", "short"),
    ("Chua-Hartley, preset sampled, h = 0.001, sampled, 40 s", "goal_chua_sampled_h0p001_T40", "short"),
    ("Example 1 tracking, preset sampled, h = 0.01, sampled, 1e4 s", "goal_ex1_sampled_h0p01_T1e4", "long"),
    ("Example 1 tracking, preset sampled, h = 0.001, sampled, 600 s", "dep_layer_cap_h0p001_sampled_T600", "long"),
    ("Chua-Hartley, preset sampled, h = 0.01, sampled, 1e4 s", "goal_chua_sampled_h0p01_T1e4", "long"),
)


def goal_rows(metrics: dict[str, dict], d_max: dict[str, float]) -> list[dict]:
    """The goals whose runs are present: measured numbers and met / not met.
    d_max: run id -> the D_max of its spec."""
    rows = []
    for what, run_id, kind in GOALS:
        m = metrics.get(run_id)
        if m is None:
            continue
        row = dict(goal=what, run=run_id, kind=kind, u_tv_lq=m["u_tv_lq"], z1_lq=m["z1_lq"],
                   D_sup=m.get("est_sup_D"), est_sup=m.get("est_sup"), t_last=m["t_last"],
                   diverged=bool(m.get("stopped_early")), D_max=d_max.get(run_id))
        if kind == "short":
            row["met"] = m["u_tv_lq"] <= GOAL_TV and m["z1_lq"] <= GOAL_Z1 and not row["diverged"]
        else:
            row["met"] = (not row["diverged"] and row["D_max"] is not None and row["D_sup"] is not None
                          and row["D_sup"] <= row["D_max"])
        rows.append(row)
    return rows

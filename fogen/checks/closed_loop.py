"""The spec's own closed loop, run as it ships (docs/method.md#closed-loop-run).

The checks before it judge the design at points of the operating region; this one runs the
loop the spec's simulation section describes (its theta, d(t), r(t), noise and actuator)
through the emitted `<name>_step` every h, u held, the plant on h / substeps
(fogen.simulation.simulate, sampled mode), from the spec's x(0) and from the corners of the
region's box (all 2^n for n <= 4, else CORNERS of them), and says whether the verdicts hold:

    FAIL   a run stops before t_end (diverged, or the step refused samples)
    WARN   the spec's own run leaves the region's box at a sample (the other checks do not
           cover it there) or has a run warning (chattering, D_hat at D_max, saturation); a
           corner's run is outside the box in its last quarter (it did not come back); the
           simulator refused the runs (not checked, and said so)
    ok     every run inside the region to t_end, no run warning
    skip   no simulation section, or no sampling period
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import sympy as sp

from fogen.checks.results import SampledCheck
from fogen.core.errors import FogenError

NAME = "closed-loop run of the spec (docs/method.md#closed-loop-run)"
CORNERS = 16          # at most this many corners of the region's box are run (all of them for n <= 4)


def check_closed_loop(build) -> SampledCheck:
    """The spec's simulation section, run sampled through `build`'s emitted C (a
    fogen.codegen.pipeline.Build) from x(0) and the region's corners; see the module docstring."""
    from fogen.simulation.simulate import simulate

    m = build.model
    if m.simulation is None or m.h is None:
        return SampledCheck(NAME, 0, 0.0, 0.0, "", status="skip",
                            message="no simulation section to run" if m.simulation is None else "no sampling period")
    t_end = float(m.simulation.t_end)
    corners = corner_states(m.region.x)
    setup = (f"sampled, h = {float(m.h):g}, t_end = {t_end:g}, from x(0) and {len(corners)} corners of the "
             "region")
    try:
        own = simulate(build, mode="sampled", progress=False, samples_only=True)
        runs = [simulate(build, mode="sampled", progress=False, samples_only=True,
                         plant=dataclasses.replace(m.simulation, x0=tuple(sp.Rational(v) for v in x0)))
                for x0 in corners]
    except FogenError as exc:        # e.g. a run too long to hold: not checked, and said so
        return SampledCheck(NAME, 0, math.nan, t_end, "", status="WARN",
                            message=f"{setup}: not run ({exc}): nothing checks this loop along a trajectory")
    reached = min(float(r.t[-1]) for r in (own, *runs))

    def result(status: str, text: str) -> SampledCheck:
        # worst / tolerance (verify --json): the earliest time a run reached / t_end
        return SampledCheck(NAME, 0, reached, t_end, "", status=status, message=f"{setup}: {text}")

    stopped = [(f"from x(0) = {_point(m.simulation.x0)}", own)] if own.stopped else []
    stopped += [(f"from the corner x(0) = {_point(x0)}", r) for x0, r in zip(corners, runs) if r.stopped]
    if stopped:
        where, first = stopped[0]
        return result("FAIL", f"{where} the run stops at t = {float(first.t[-1]):.6g}: {first.stopped} "
                              f"({len(stopped)} of {1 + len(runs)} runs stop); the verdicts above do not hold for "
                              "this loop in its region: shrink region.x to where it holds, or lower the gains "
                              "or h")
    findings = []
    left = leaves_region(own, m.region)
    if left is not None:
        findings.append(f"from x(0): {left}")
    findings += [w.message for w in own.warnings if w.kind != "out_of_region" or left is None]
    away = [(x0, r, outside_at_the_end(r, m.region)) for x0, r in zip(corners, runs)]
    away = [(x0, r, text) for x0, r, text in away if text is not None]
    if away:
        x0, first, text = away[0]
        frozen = next((w for w in first.warnings if w.kind == "out_of_region"), None)
        why = ("; the region guard froze the estimates there (OUT_OF_REGION at "
               f"{int(frozen.value)} samples from t = {frozen.first_t:.6g}) and nothing brings the loop back: "
               "firmware needs its fallback controller (docs/method.md#region-guard)") if frozen else ""
        findings.append(f"from {len(away)} of {len(corners)} corners the run does not return to the region "
                        f"(from {_point(x0)}: {text}{why})")
    if findings:
        return result("WARN", "; ".join(findings))
    return result("ok", f"every run inside the region to t = {reached:.6g}, no run warning")


def corner_states(box) -> list[tuple[float, ...]]:
    """Corners of the box [lo_i, hi_i]: all 2^n for n <= 4, else CORNERS of them, drawn with a
    fixed seed (the same corners on every run), in the order of their binary codes."""
    n = len(box)
    if 2 ** n <= CORNERS:
        codes = range(2 ** n)
    else:
        codes = sorted(np.random.default_rng(0).choice(2 ** n, size=CORNERS, replace=False).tolist())
    return [tuple(box[i][(code >> (n - 1 - i)) & 1] for i in range(n)) for code in codes]


def _outside(res, region):
    """(x, lo, hi, out): the run's states, the box, and which state is outside it at each row."""
    x = np.column_stack([res.column(f"x{i}") for i in range(1, len(region.x) + 1)])
    lo = np.array([b[0] for b in region.x])
    hi = np.array([b[1] for b in region.x])
    return x, lo, hi, (x < lo) | (x > hi)


def leaves_region(res, region) -> str | None:
    """Where the run's x or r first leaves the region's box (at a logged row), or None."""
    x, lo, hi, out_x = _outside(res, region)
    r = res.column("r")
    out_r = (r < region.r[0]) | (r > region.r[1])
    rows = np.flatnonzero(out_x.any(axis=1) | out_r)
    if rows.size == 0:
        return None
    k = int(rows[0])
    t = float(res.t[k])
    if out_x[k].any():
        i = int(np.flatnonzero(out_x[k])[0])
        what = f"x{i + 1} = {x[k, i]:.4g} outside [{lo[i]:g}, {hi[i]:g}]"
    else:
        what = f"r = {r[k]:.4g} outside [{region.r[0]:g}, {region.r[1]:g}]"
    return (f"the run leaves the operating region at t = {t:.6g} ({what}; {rows.size} of {len(res.t)} samples "
            "outside): the checks above cover the region only")


def outside_at_the_end(res, region) -> str | None:
    """Whether a run is outside the region's box in its last quarter (it did not come back: a
    run that starts on the box's corner leaves it at once, which says nothing), or None."""
    t = res.t
    last = t >= t[0] + 0.75 * (t[-1] - t[0])
    out = _outside(res, region)[3].any(axis=1) & last
    if not out.any():
        return None
    return (f"{np.count_nonzero(out)} of the last quarter's {np.count_nonzero(last)} samples outside, "
            f"the last at t = {float(t[np.flatnonzero(out)[-1]]):.6g}")


def _point(values) -> str:
    return "(" + ", ".join(f"{float(v):g}" for v in values) + ")"

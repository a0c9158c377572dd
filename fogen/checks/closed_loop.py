"""The spec's own closed loop, run as it ships (docs/method.md#closed-loop-run).

The checks before it judge the design at points of the operating region; this one runs the
loop the spec's simulation section describes (its theta, d(t), r(t), x(0), noise and
actuator) through the emitted `<name>_step` every h, u held, the plant on h / substeps
(fogen.simulation.simulate, sampled mode), and says whether the verdicts hold along it:

    FAIL   the run stops before t_end (diverged, or the step refused samples)
    WARN   x or r leaves the region's box at a sample (the other checks do not cover it
           there), or a run warning fires (chattering, D_hat at D_max, saturation): what, when
    ok     to t_end inside the region, no run warning
    skip   no simulation section, or no sampling period
"""

from __future__ import annotations

import numpy as np

from fogen.checks.results import SampledCheck

NAME = "closed-loop run of the spec (docs/method.md#closed-loop-run)"


def check_closed_loop(build) -> SampledCheck:
    """The spec's simulation section, run sampled through `build`'s emitted C (a
    fogen.codegen.pipeline.Build); see the module docstring for the verdicts."""
    from fogen.simulation.simulate import simulate

    m = build.model
    if m.simulation is None or m.h is None:
        return SampledCheck(NAME, 0, 0.0, 0.0, "", status="skip",
                            message="no simulation section to run" if m.simulation is None else "no sampling period")
    res = simulate(build, mode="sampled", progress=False, samples_only=True)
    t_end = float(m.simulation.t_end)
    run = f"sampled, h = {float(m.h):g}, t_end = {t_end:g}"

    def result(status: str, text: str) -> SampledCheck:
        # worst / tolerance (verify --json): the time the run reached / t_end
        return SampledCheck(NAME, 0, float(res.t[-1]), t_end, "", status=status, message=f"{run}: {text}")

    if res.stopped:
        return result("FAIL", f"the run stops at t = {float(res.t[-1]):.6g}: {res.stopped}; the verdicts above "
                              "do not hold for this spec's loop")
    findings = []
    left = leaves_region(res, m.region)
    if left is not None:
        findings.append(left)
    findings += [w.message for w in res.warnings if w.kind != "out_of_region" or left is None]
    if findings:
        return result("WARN", "; ".join(findings))
    return result("ok", f"inside the region to t = {float(res.t[-1]):.6g}, no run warning")


def leaves_region(res, region) -> str | None:
    """Where the run's x or r first leaves the region's box (at a logged row), or None."""
    x = np.column_stack([res.column(f"x{i}") for i in range(1, len(region.x) + 1)])
    lo = np.array([b[0] for b in region.x])
    hi = np.array([b[1] for b in region.x])
    r = res.column("r")
    out_x = (x < lo) | (x > hi)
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

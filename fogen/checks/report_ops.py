"""Floating-point operation counts of the size report (fogen.checks.report) that the
expression graphs do not give: the integrator's functions per instance
(`integrator_ops`, templates/fracint.c.j2), one controller step (`step_ops`, a StepOps)
and the step and simulation drivers per call (`driver_ops`), from the schemes and sizes
in the build's manifest.
"""

from __future__ import annotations

from fogen.checks.report_types import StepOps
from fogen.codegen.emit import EmittedCode


def integrator_ops(dim: int, window: int, modes: int, classical: bool = False) -> dict[str, int]:
    """Floating-point operations (+ - * /) per call of each integrator function for
    one instance of `dim` components (templates/fracint.c.j2); commit: steady
    state, the step every node takes once the window has filled (per component:
    the stored modes 2 products and 2 sums each, the four lanes 3 sums, the
    window 2 K, the corrector constant 1)."""
    if classical:      # alpha = 1, trapezoidal PECE (h/2 formed once per call)
        return {"init": 2 * dim + 1, "next_time": 2, "predict": 2 * dim + 1, "correct": 2 * dim + 1,
                "commit": 2 * dim + 1, "beyond_horizon": 0}
    return {"init": 2 * dim, "next_time": 2, "predict": 2 * dim, "correct": 2 * dim,
            "commit": dim * (4 * modes + 2 * window + 4), "beyond_horizon": 0}


def _scheme_ops(code: EmittedCode, instance: str) -> dict[str, int] | None:
    for s in code.manifest.schemes:
        if s.instance == instance:
            return integrator_ops(s.dim, s.window, s.modes, s.alpha == 1.0)
    return None


def step_ops(code: EmittedCode) -> StepOps | None:
    """Operations of one <name>_step (steady state), or None without a step function."""
    fi = _scheme_ops(code, "ctrl")
    if fi is None:
        return None
    graphs = {f.name: f.ops for f in code.functions}
    return StepOps(control_law=graphs["control_law"], input_gain=graphs.get("input_gain", 0),
                   predict=fi["predict"], correct=fi["correct"], commit=fi["commit"])


def driver_ops(code: EmittedCode) -> dict[str, int]:
    """Unprefixed name -> operations per call of the step and of the simulation
    drivers (steady state; sim_run: per node; smp_run: per sample, i.e. SUBSTEPS
    plant nodes and one step); {} when they were not emitted."""
    st = step_ops(code)
    if st is None:
        return {}
    graphs = {f.name: f.ops for f in code.functions}
    nx = code.sizes["NX"]
    out = dict(step=st.total, init=0, ctrl_size=0, last_u=0, estimates=0, last_status=0)
    sim = _scheme_ops(code, "sim")
    rhs = graphs["control_law"] + graphs["plant_rhs"]
    out.update(sim_step=sim["next_time"] + sim["predict"] + sim["correct"] + sim["commit"] + 2 * rhs,
               sim_init=rhs + sim["init"], sim_next_time=sim["next_time"], sim_read=0, sim_size=0, sim_times=0)
    out["sim_run"] = out["sim_step"] + nx          # plus fabs(x_i) of the divergence check
    plant = _scheme_ops(code, "plant")
    node = plant["next_time"] + plant["predict"] + plant["correct"] + plant["commit"] + 2 * graphs["plant_rhs"] + nx
    sample = st.total + graphs["plant_rhs"] + 2 * nx   # the step, f with the new u, the mean
    out.update(smp_run=code.sizes["SUBSTEPS"] * node + sample, smp_init=st.total + graphs["plant_rhs"] + plant["init"],
               smp_read=0, smp_size=0, smp_times=0)
    if "REF_WINDOW" in code.sizes:     # <name>_ref_step (templates/ref.c.j2): the difference, then per mode
        K, M = code.sizes["REF_WINDOW"], code.sizes["REF_MODES"]   # 2 products and 3 sums, per window slot 2
        out.update(ref_init=0, ref_step=2 if M == 0 else 1 + 5 * M + 2 * K, ref_beyond_horizon=0, ref_size=0)
        out["smp_run_ref"] = out["smp_run"] + out["ref_step"]
    return out

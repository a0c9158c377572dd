"""The table of the expression functions every build emits.

One FunctionSpec per C function: its ports (with the symbols each input
carries) and the derived expressions of each output. emit.py compiles and
prints them; fogen verify evaluates the same expressions in 40 digits.
"""

from __future__ import annotations

import sympy as sp

from fogen.codegen.ir import FunctionSpec, Port
from fogen.design.derive import Derivation


def function_table(ctrl: Derivation) -> tuple[FunctionSpec, ...]:
    """The expression functions every build emits: the one table emit, the checks and
    the manifest read."""
    m = ctrl.model
    PREFIX = m.name.upper()
    est = tuple(s.symbol for s in m.estimates)
    t = Port("t", (m.t,), 1, "time [s] since the controller started (epsilon(t) = exp(-a t))", scalar=True)
    x = Port("x", m.x, m.n, "measured state x_1..x_n")
    r = Port("r", (m.r,), 1, "reference r(t)", scalar=True)
    dr = Port("dr", (m.dr,), 1, "its Caputo derivative D^alpha r(t)", scalar=True)
    e = Port("est", est, len(est), f"controller estimates, layout {PREFIX}_EST_*")
    # runtime gains (docs/method.md#runtime-gains): one more input of every function that uses them
    gain_port = Port("gains", tuple(g.symbol for g in m.gains), len(m.gains),
                     f"the gains, layout {PREFIX}_GAIN_* (the v of a {m.name}_gains)")
    gain_symbols = frozenset(gain_port.symbols)

    def gains_of(*outputs) -> tuple[Port, ...]:
        """(gain_port,) when the outputs depend on a runtime gain, else ()."""
        exprs = [e for es in outputs for e in es]
        deps = frozenset().union(*(ctrl.dag.base_dependencies(sp.sympify(e)) for e in exprs)) if exprs else frozenset()
        return (gain_port,) if deps & gain_symbols else ()

    gains = gains_of((ctrl.u,), ctrl.adaptive_law)
    z_out = Port("z", None, m.n, "virtual errors z_1..z_n")
    specs = [
        FunctionSpec("control_law", "The control u (eq:equn) and the adaptive-law right-hand sides D^alpha est "
         "(eq:eqAL_1, eq:eqALi, eq:eqALn), evaluated together (they share most of their terms).",
         (t, x, r, dr, e, *gains),
         (Port("u", None, 1, "control input u", scalar=True),
          Port("dest", None, len(est), "D^alpha of each estimate, same layout as est")),
         ((ctrl.u,), tuple(ctrl.adaptive_law))),
    ]
    if m.n > 1:
        specs.append(FunctionSpec("errors", "Virtual errors z_i and virtual controls alpha_i, for logging.",
                      (x, r, dr, e, *gains_of(ctrl.z, ctrl.virtual_control)), (z_out, Port("alpha", None, m.n - 1, "virtual controls alpha_1..alpha_{n-1}")),
                      (tuple(ctrl.z), tuple(ctrl.virtual_control))))
    else:
        specs.append(FunctionSpec("errors", "Virtual error z_1 (n = 1: no virtual control), for logging.",
                      (x, r, dr, e, *gains_of(ctrl.z)), (z_out,), (tuple(ctrl.z),)))
    specs.append(FunctionSpec("input_gain", "The known input gain g(x); the step function refuses to divide by a |g| "
                  "below {PREFIX}_G_MIN.".replace("{PREFIX}", PREFIX), (x,),
                  (Port("g", None, 1, "g(x)", scalar=True),), ((m.g,),)))
    theta = tuple(s.symbol for s in m.theta_slots)
    specs.append(FunctionSpec(
        "plant_rhs", "Plant right-hand side D^alpha x = f(x, u, theta, d) (eq:eqPro), for simulation.",
        (Port("t", (m.t,), 1, "time (the plant class is autonomous; kept for a uniform signature)", scalar=True),
         x, Port("u", (m.u,), 1, "control input", scalar=True),
         Port("theta", theta, len(theta), f"true parameters theta_1, ..., theta_n (layout {PREFIX}_THETA_*)"),
         Port("d", (m.d,), 1, "disturbance value d(t)", scalar=True)),
        (Port("dx", None, m.n, "D^alpha x_1..x_n"),), (tuple(ctrl.plant_rhs),)))
    return tuple(specs)

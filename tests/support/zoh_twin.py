"""The sampled loop in Python, for checking the emitted C sampled driver (<name>_smp_*):
the plant by the Python twin of the fixed-memory integrator (step h / substeps, plain start,
the mean of f before and after the jump of u at a sample node) with f from the CasADi graph
`plant_rhs`, and u from a callback at every sample."""

from __future__ import annotations

import numpy as np

from fogen.fractional.caputo import reference_signal, signal_function
from fogen.fractional.fixed_memory import FixedMemoryIntegrator, design_scheme


def plant_rhs(ctrl, code):
    """f(t, x, u) of the plant (true theta, the spec's d) from the CasADi graph."""
    sim = ctrl.model.simulation
    dist = signal_function(sim.d)
    theta = np.array([float(v) for v in sim.theta])
    plant = next(f.function for f in code.functions if f.name == "plant_rhs")

    def f(t, x, u):
        return np.array(plant(t, x, u, theta, dist(np.array([t]))[0])).ravel()

    return f


def reference(ctrl):
    """(r(t), D^alpha r(t)) as floats, from the spec's r."""
    ref = reference_signal(ctrl.model.simulation.r, ctrl.model.alpha)

    def at(t):
        ta = np.array([t])
        return float(ref.value(ta)[0]), float(ref.caputo(ta)[0])

    return at


def zoh_loop(ctrl, code, nodes: int, control) -> np.ndarray:
    """Rows [t, u, x_1..x_n] at every plant node 0..nodes-1 of the sampled loop: control(k, t, y)
    gives the u held from sample k (at t = k h, with y the plant state there) to the next."""
    m = ctrl.model
    S, h = code.manifest.substeps, m.h
    f = plant_rhs(ctrl, code)
    x = np.array([float(v) for v in m.simulation.x0])
    u = control(0, 0.0, x)
    twin = FixedMemoryIntegrator(design_scheme(m.alpha, h / S, m.horizon, m.tol, graded_startup=False), x,
                                 f(0.0, x, u), graded_startup=False)
    rows = [np.concatenate([[0.0, u], x])]
    for k in range(nodes - 1):
        t = twin.next_time()
        y = twin.correct(f(t, twin.predict(), u))
        fy = f(t, y, u)
        if (k + 1) % S == 0:                          # a sample: the controller sees y
            u_new = control((k + 1) // S, t, y)
            if u_new != u:
                fy = (fy + f(t, y, u_new)) * 0.5
                u = u_new
        twin.commit(y, fy)
        rows.append(np.concatenate([[t, u], y]))
    return np.array(rows)

"""Implicit product integration of the joint continuous-time loop, solved by Newton.

The continuous-time closed loop of the paper (eq:eqPro with u of eq:equn and the
adaptive laws eq:eqAL_1, eq:eqALi, eq:eqALn) is one commensurate system

    D^alpha X = F(t, X),  X = [x; est],
    F(t, X) = [plant_rhs(x, u(t, x, r, dr, est), theta, d); dest(t, x, r, dr, est)],

built here from the derivation's expressions of the build's `control_law` and
`plant_rhs` functions (the same sympy -> CasADi conversion as the emitted C), with
Jacobians by CasADi's automatic differentiation, and integrated on full memory by an
implicit product rule of fogen.fractional.implicit (RULES: "implicit" = fractional
backward Euler, order 1, L-stable-like; "implicit-trapezoid" = the explicit PECE's
corrector solved exactly, order 1 + a on E_a(-t^a), A- but not L-stable).

The robust term.  sg(z_n, eps) = z_n/sqrt(z_n^2 + eps^2) with the paper's eps(t) = exp(-a t)
becomes steeper than the Newton model can follow (slope D_hat/eps; any second-order
coupling of the other unknowns moves z_n by more than eps).  Each sg node of the
derivation is therefore an algebraic unknown p of its own, sg = tanh(p), with the equation

    H = max(eps, eps_floor) sinh(p) - z_n = 0,

whose solution is tanh(p) = sg(z_n, eps) exactly (eps_floor: the smallest normal, as the
emitted C).  The augmented system is smooth and well conditioned for every eps: as
eps -> 0, H says "z_n = 0 or sg = sign(z_n)", and on z_n = 0 sg is the multiplier that
keeps the loop there (the equivalent control of a sliding mode).  p is kept in [-700, 700]
(e^p finite).  Where Newton stalls (z_n must cross the layer within one step: p moves by
O(1) per Newton step in the saturated branches) it restarts from p = asinh(z_n/eps) of the
predicted state and from p = 0.  A node Newton does not solve from any of them ends the
run (`stopped` says where).  The solve is in double whatever the build's precision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fogen.fractional.implicit import NEWTON_TOL, PRODUCT_RULES

#: solver name (--solver, SimulationResult.solver_id) -> product rule (fogen.fractional.implicit.PRODUCT_RULES)
RULES = {"implicit": "euler", "implicit-trapezoid": "trapezoid"}
P_MAX = 700.0           # |p| of sg = tanh(p): e^p stays finite in double


@dataclass
class ClosedLoop:
    """CasADi functions of the joint loop, sg(z_n, eps) nodes as unknowns sigma:
    FJ(t, X, sigma, r, dr, d, theta) -> (F, H, dF/d[X; sigma], dH/d[X; sigma]);
    U(t, X, sigma, r, dr) -> u; SG(t, X, r, dr) -> the sg values (sigma's start)."""
    FJ: object
    U: object
    SG: object
    n: int
    n_est: int
    n_sigma: int


def closed_loop(ctrl, open_loop: bool = False, free_projection: bool = False) -> ClosedLoop:
    """The joint loop of the derivation (the expressions of `control_law` and `plant_rhs`,
    fogen.codegen.functions), converted to CasADi as the emitted C is, except that every
    sg node becomes an unknown sigma with its equation H. open_loop: u = 0 and the
    estimates frozen (the C joint driver's uncontrolled run). free_projection: the D_max
    projection of the D_hat law, f - U(D_hat - D_max) max(0, f), without its switch U (the
    free law f; the caller clamps D_hat through the history instead, as the C drivers do)."""
    import casadi as ca
    import sympy as sp

    from fogen.codegen.casadi_graph import SympyToCasadi
    from fogen.codegen.functions import function_table
    from fogen.design.vocabulary import SmoothSign

    specs = {fs.name: fs for fs in function_table(ctrl)}
    law, plant = specs["control_law"], specs["plant_rhs"]
    dag = ctrl.dag
    t, r, dr, d = (ca.SX.sym(s) for s in ("t", "r", "dr", "d"))
    n, n_est = ctrl.model.n, len(ctrl.model.estimates)
    X = ca.SX.sym("X", n + n_est)
    theta = ca.SX.sym("theta", len(plant.inputs[3].symbols))
    sigmas, H, sg_values = [], [], []

    class Converter(SympyToCasadi):
        def _node(self, e):
            if type(e) is SmoothSign:
                z, eps = self(e.args[0]), self(e.args[1])
                p = ca.SX.sym(f"p{len(sigmas)}")
                e_eff = ca.fmax(eps, self.eps_floor)
                sigmas.append(p)
                H.append(e_eff * ca.sinh(p) - z)
                sg_values.append(ca.asinh(z / e_eff))
                return ca.tanh(p)
            if type(e) is sp.Heaviside and free_projection:
                return ca.SX(0.0)        # U(D_hat - D_max) of the projection (modifications.project)
            return super()._node(e)

    sources = {"t": t, "x": X[:n], "r": r, "dr": dr, "est": X[n:]}
    leaves = {s: sources[p.name][k] for p in law.inputs for k, s in enumerate(p.symbols)}
    if open_loop:
        u, dest = ca.SX(0.0), ca.SX.zeros(n_est)
    else:
        conv = Converter(dag, leaves, "double")
        for s in dag.needed(law.flat_exprs):
            conv(s)
        u = conv(law.exprs[0][0])
        dest = ca.vertcat(*[conv(e) for e in law.exprs[1]]) if law.exprs[1] else ca.SX.zeros(0)
    sources.update(u=u, theta=theta, d=d)
    pleaves = {s: sources[p.name][k] for p in plant.inputs for k, s in enumerate(p.symbols)}
    pconv = SympyToCasadi(dag, pleaves, "double")
    dx = ca.vertcat(*[pconv(e) for e in plant.exprs[0]])
    F = ca.vertcat(dx, dest)
    sig = ca.vertcat(*sigmas) if sigmas else ca.SX.zeros(0)
    Hv = ca.vertcat(*H) if H else ca.SX.zeros(0)
    W = ca.vertcat(X, sig)
    args = [t, X, sig, r, dr, d, theta]
    FJ = ca.Function("closed_loop", args, [F, Hv, ca.jacobian(F, W), ca.jacobian(Hv, W)])
    U = ca.Function("closed_loop_u", [t, X, sig, r, dr], [u])
    sg = ca.vertcat(*sg_values) if sg_values else ca.SX.zeros(0)
    SG = ca.Function("closed_loop_sg", [t, X, r, dr], [sg])
    return ClosedLoop(FJ, U, SG, n, n_est, len(sigmas))


def describe(rule: str, h: float) -> str:
    """SimulationResult.solver of an implicit run."""
    what = {"euler": "implicit product-rectangle (fractional backward Euler, order 1)",
            "trapezoid": "implicit product-trapezoid (order 1 + alpha)"}[rule]
    return (f"{what} of [x; est], full memory, uniform step h = {h:g}, corrector and sg(z_n, eps) = sigma "
            f"solved by Newton (CasADi Jacobian, tol {NEWTON_TOL:g}), double precision")


def run_joint_implicit(ctrl, code, t_end: float, uncontrolled: bool, rule: str, divergence_bound: float,
                       signals):
    """(times, x, u, inputs, est, stopped, notes) of the joint loop by the implicit rule:
    the pieces simulate._result assembles. signals(times) -> the columns r, D^alpha r, d."""
    m = ctrl.model
    sim = m.simulation
    h = float(m.h)
    d_max = None if m.D_max is None or uncontrolled else float(m.D_max)
    loop = closed_loop(ctrl, open_loop=uncontrolled, free_projection=d_max is not None)
    n = loop.n
    n_steps = int(np.floor(t_end / h * (1 + 1e-12)))
    times = h * np.arange(n_steps + 1)
    inputs = signals(times)
    theta = np.array([float(v) for v in sim.theta])
    y0 = np.array([float(v) for v in sim.x0] + [float(v) for v in sim.est0])
    a0 = np.array(loop.SG(0.0, y0, inputs[0, 0], inputs[0, 1])).ravel()

    def fj(q, t, y, a):
        F, H, JF, JH = loop.FJ(t, y, a, inputs[q, 0], inputs[q, 1], inputs[q, 2], theta)
        return (np.array(F).ravel(), np.array(H).ravel(), np.array(JF).reshape(y.size, -1),
                np.array(JH).reshape(a.size, -1))

    def stop(q, y):
        return not np.all(np.isfinite(y)) or np.max(np.abs(y[:n])) > divergence_bound

    def restarts(q, t, y):
        """p = asinh(z_n/eps) of the predicted state (off the layer), and p = 0 (on it)."""
        return [np.array(loop.SG(t, y, inputs[q, 0], inputs[q, 1])).ravel(), np.zeros(loop.n_sigma)]

    clamp = None
    if d_max is not None:
        j = n + [s.name for s in m.estimates].index("D")

        def clamp_d(y, F, C, w):
            """D_hat in [0, D_max] through the history (docs/method.md#d-max-projection)."""
            b = min(max(y[j], 0.0), d_max)
            if b != y[j]:
                y[j], F[j] = b, (b - C[j]) / w
            return y, F
        clamp = clamp_d

    method = PRODUCT_RULES[rule](float(m.alpha), h)
    res = method.solve_dae(fj, y0, n_steps, a0, stop=stop, bounds=(-P_MAX, P_MAX),
                           restarts=restarts if loop.n_sigma else None, clamp=clamp)
    rows = len(res.t)
    Y = res.Y
    u = np.array(loop.U.map(rows)(res.t[None, :], Y.T, res.A.T, inputs[:rows, 0][None, :],
                                  inputs[:rows, 1][None, :])).ravel()
    stopped, notes = None, []
    if res.stall is not None:
        eps = max(math.exp(-float(m.a) * res.stall.t), float(m.eps_min))
        stopped = f"{res.stall} (eps(t) = {eps:.3g})"
    elif rows < n_steps + 1:
        bad = np.flatnonzero(~np.isfinite(Y[-1, :n]) | (np.abs(Y[-1, :n]) > divergence_bound))
        stopped = (f"{', '.join(f'x{i + 1}' for i in bad)} beyond {divergence_bound:g} at t = {res.t[-1]:.6g} "
                   "(diverged)")
    notes.append(f"implicit solver: Newton steps per node max {int(res.newton.max(initial=0))}, mean "
                 f"{float(res.newton[1:].mean()) if rows > 1 else 0.0:.2f}"
                 + (f"; {res.restarted} nodes solved from a restart of p (sg = tanh(p))" if res.restarted else ""))
    if code.precision != "double":
        notes.append(f"the implicit solver integrates in double (the build's precision is {code.precision})")
    return res.t, Y[:, :n], u, inputs[:rows], Y[:, n:], stopped, notes

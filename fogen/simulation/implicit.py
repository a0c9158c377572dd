"""Implicit product integration of the joint continuous-time loop, solved by Newton.

The continuous-time closed loop of the paper (eq:eqPro with u of eq:equn and the
adaptive laws eq:eqAL_1, eq:eqALi, eq:eqALn) is one commensurate system

    D^alpha X = F(t, X),  X = [x; est],
    F(t, X) = [plant_rhs(x, u(t, x, r, dr, est), theta, d); dest(t, x, r, dr, est)],

built here from the derivation's expressions of the build's `control_law` and
`plant_rhs` functions (the same sympy -> CasADi conversion as the emitted C), with
Jacobians by CasADi's automatic differentiation.  On the uniform grid t_q = q h (full
memory, exact weights)

    X_q = X_0 + sum_{j < q} w_{q,j} F_j + w_0 F(t_q, X_q)                        (*)

with either product rule (F replaced by a piecewise-constant or piecewise-linear
interpolant, the kernel (t - s)^(alpha-1)/Gamma(alpha) integrated exactly):

  euler       product rectangle, right end point (fractional backward Euler):
              w_{q,j} = b_{q-j}, b_k = h^a ((k+1)^a - k^a)/Gamma(1+a) for j >= 1 (F_0 unused),
              w_0 = b_0 = h^a/Gamma(1+a); order 1.  On D^a y = -lambda y its amplification
              tends to 0 as lambda h^a -> infinity (L-stable-like): a very stiff mode is damped.
  trapezoid   product trapezoid, the weights of fogen.fractional.product_integration
              (w_0 = h^a/Gamma(2+a)); order 1 + a on E_a(-t^a): the explicit PECE's corrector
              solved exactly instead of evaluated once at the predictor.  A-stable-like, not
              L-stable (at a = 1 the trapezoidal rule, amplification -> -1): a very stiff mode
              alternates instead of being damped.

The robust term.  sg(z_n, eps) = z_n/sqrt(z_n^2 + eps^2) with the paper's eps(t) = exp(-a t)
becomes steeper than the Newton model can follow (slope D_hat/eps; any second-order
coupling of the other unknowns moves z_n by more than eps).  Each sg node of the
derivation is therefore an unknown sigma of its own, with the algebraic equation

    H = sigma hypot(z_n, max(eps, eps_floor)) - z_n = 0,

whose solution is sigma = sg(z_n, eps) exactly (eps_floor: the smallest normal, as the
emitted C).  The augmented system [(*); H = 0] is smooth and well conditioned for every
eps: as eps -> 0, H says "z_n = 0 or sigma = sign(z_n)", and on z_n = 0 sigma is the
multiplier that keeps the loop there (the equivalent control of a sliding mode).

(*) with H = 0 is solved at every node by Newton from the predictor (C + w_0 F_{q-1}, the
last sigma): W = [X; sigma], R(W) = [X - C - w_0 F(t_q, X, sigma); H(X, sigma)],
W <- W - s R'(W)^{-1} R(W), s = 1, halved while |R|_2 does not decrease; converged when
a full step has |dW|_inf <= tol (1 + |W|_inf); p is kept in [-700, 700] (e^p finite).  Where
Newton stalls (z_n must cross the layer within one step: p moves by O(1) per Newton step in
the saturated branches) it restarts from p = asinh(z_n/eps) of the predicted state and from
p = 0.  A node Newton does not solve from any of them ends the run (`stopped` says where).  The history sums run by online fast convolution
(product_integration.online_convolution), O(N log^2 N) for N nodes; the solve is in
double whatever the build's precision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fogen.fractional.product_integration import online_convolution, uniform_weights

#: solver name (--solver, SimulationResult.solver_id) -> product rule
RULES = {"implicit": "euler", "implicit-trapezoid": "trapezoid"}
NEWTON_TOL = 1e-12
NEWTON_MAX_ITER = 50
MAX_HALVINGS = 60
P_MAX = 700.0           # |p| of sg = tanh(p): e^p stays finite in double


class NewtonStall(RuntimeError):
    """Newton did not solve the corrector equation at one node."""

    def __init__(self, t: float, iters: int, residual: float):
        super().__init__(f"implicit corrector: Newton did not converge at t = {t:.6g} "
                         f"({iters} steps, |R| = {residual:.3g})")
        self.t, self.iters, self.residual = t, iters, residual


def rectangle_weights(alpha: float, h: float, n: int) -> np.ndarray:
    """b_k = h^a ((k+1)^a - k^a)/Gamma(1+a), k = 0..n (b_0 = h^a/Gamma(1+a) is the
    implicit weight); (k+1)^a - k^a = k^a expm1(a log1p(1/k)) without cancellation."""
    k = np.arange(n + 1, dtype=float)
    b = np.empty(n + 1)
    b[0] = 1.0
    b[1:] = k[1:] ** alpha * np.expm1(alpha * np.log1p(1.0 / k[1:]))
    return b * h ** alpha / math.gamma(1.0 + alpha)


def rule_weights(alpha: float, h: float, n: int, rule: str) -> tuple[np.ndarray, np.ndarray]:
    """(weights by distance d = 0..n, weight of F_0 at each node q = 0..n) of the rule."""
    if rule == "euler":
        return rectangle_weights(alpha, h, n), np.zeros(n + 1)
    if rule == "trapezoid":
        return uniform_weights(alpha, h, n)      # c[d]: the full hat; R[q]: right half of the hat at t = 0
    raise ValueError(f"unknown product rule {rule!r} (euler | trapezoid)")


def _norm(R: np.ndarray) -> float:
    """|R|_2, inf when R is not finite (scaled: no overflow for large finite entries)."""
    if not np.all(np.isfinite(R)):
        return math.inf
    big = float(np.max(np.abs(R))) if R.size else 0.0
    return big * float(np.linalg.norm(R / big)) if big > 0.0 else 0.0


@dataclass
class ImplicitRun:
    t: np.ndarray                 # nodes reached, q h
    Y: np.ndarray                 # the states there, shape (len(t), dim)
    A: np.ndarray                 # the algebraic unknowns there, shape (len(t), k)
    newton: np.ndarray            # Newton steps per node (0 at t = 0)
    stall: NewtonStall | None     # why the run ended early, if Newton did
    restarted: int = 0            # nodes solved only from a restart value of the algebraic unknowns


def solve_implicit(alpha: float, fj, y0, h: float, n_steps: int, rule: str = "euler", a0=(),
                   tol: float = NEWTON_TOL, max_iter: int = NEWTON_MAX_ITER, stop=None,
                   bounds: tuple[float, float] | None = None, restarts=None, clamp=None) -> ImplicitRun:
    """D^alpha y = F(t, y, a), H(t, y, a) = 0 on t_q = q h, q = 0..n_steps, by the implicit
    product `rule` (module docstring), full memory.  fj(q, t, y, a) -> (F, H, dF/d[y; a],
    dH/d[y; a]) at node q (q indexes the caller's precomputed inputs); a0: the algebraic
    unknowns at t = 0 (none for a plain ODE: H and its Jacobian then have 0 rows).
    stop(q, y) -> True ends the run after node q (divergence); bounds: every Newton iterate
    of the algebraic unknowns is projected onto [lower, upper]; restarts(q, t, y) -> further
    starting values of the algebraic unknowns, tried in turn where Newton stalls; clamp(y, F,
    C, w0) -> (y, F): applied to each solved node before it is committed (a projection
    through the history: a clamped component commits F = (y - C)/w0, the value that solves
    (*) at the clamped y)."""
    y0 = np.atleast_1d(np.asarray(y0, dtype=float))
    a0 = np.asarray(a0, dtype=float).ravel()
    dim, k = y0.size, a0.size
    ker, right0 = rule_weights(float(alpha), float(h), n_steps, rule)
    w = float(ker[0])
    f0 = np.asarray(fj(0, 0.0, y0, a0)[0], dtype=float).ravel()
    Y = np.empty((n_steps + 1, dim))
    A = np.empty((n_steps + 1, k))
    Y[0], A[0] = y0, a0
    newton = np.zeros(n_steps + 1, dtype=int)
    lhs = np.hstack([np.eye(dim), np.zeros((dim, k))])
    lower, upper = bounds if bounds is not None else (-np.inf, np.inf)
    state = {"f": f0, "a": a0, "done": 0, "stall": None, "restarted": 0}

    class _Stop(Exception):
        pass

    def residual(q, t, C, W):
        F, H, JF, JH = fj(q, t, W[:dim], W[dim:])
        R = np.concatenate([W[:dim] - C - w * F, H])
        return F, R, np.vstack([lhs - w * JF, JH])

    def newton_solve(q: int, t: float, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """From the predictor and the last algebraic unknowns; if Newton stalls there, again from
        each of restarts(q, t, predictor) (other starting values of the algebraic unknowns)."""
        y_pred = C + w * state["f"]
        try:
            return newton_from(q, t, C, np.concatenate([y_pred, state["a"]]))
        except NewtonStall as first:
            for a_start in (restarts(q, t, y_pred) if restarts is not None else ()):
                try:
                    out = newton_from(q, t, C, np.concatenate([y_pred, np.clip(a_start, lower, upper)]))
                except NewtonStall:
                    continue
                state["restarted"] += 1
                return out
            raise first from None

    def newton_from(q: int, t: float, C: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        F, R, JR = residual(q, t, C, W)
        it = 0
        for it in range(1, max_iter + 1):
            dW = np.linalg.solve(JR, -R)
            if not np.all(np.isfinite(dW)):
                break
            if np.max(np.abs(dW)) <= tol * (1.0 + np.max(np.abs(W))):
                W = W + dW
                W[dim:] = np.clip(W[dim:], lower, upper)
                F = residual(q, t, C, W)[0]
                return W, F, it
            norm = _norm(R)
            step = 1.0
            for _ in range(MAX_HALVINGS):
                trial = W + step * dW
                trial[dim:] = np.clip(trial[dim:], lower, upper)
                F_new, R_new, JR_new = residual(q, t, C, trial)
                if _norm(R_new) < norm:
                    break
                step *= 0.5
            else:
                break
            W, F, R, JR = trial, F_new, R_new, JR_new
        raise NewtonStall(t, it, _norm(R))

    def step(u: int, accs):
        q = u + 1
        t = q * h
        C = y0 + right0[q] * f0 + accs[0]
        try:
            W, F, iters = newton_solve(q, t, C)
        except NewtonStall as exc:
            state["stall"] = exc
            raise _Stop from None
        if clamp is not None:
            y, F = clamp(W[:dim].copy(), F.copy(), C, w)
            W = np.concatenate([y, W[dim:]])
        Y[q], A[q], newton[q] = W[:dim], W[dim:], iters
        state["f"], state["a"], state["done"] = F, W[dim:], q
        if stop is not None and stop(q, W[:dim]):
            raise _Stop
        return F

    try:
        online_convolution(n_steps, dim, [ker], step)
    except _Stop:
        pass
    done = state["done"]
    return ImplicitRun(h * np.arange(done + 1), Y[:done + 1], A[:done + 1], newton[:done + 1], state["stall"],
                       state["restarted"])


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

    res = solve_implicit(float(m.alpha), fj, y0, h, n_steps, rule, a0, stop=stop, bounds=(-P_MAX, P_MAX),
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

"""The frozen Jacobian of the sampled loop over the operating region (docs/method.md#sampled-data-check).

At a sample the controller reads x_k, corrects its estimates with the PECE (whose implicit
weight c_0 = h^a / Gamma(a + 2) makes est_k depend on x_k within the same sample) and holds
u_k until the next one. Frozen at a point (x, est, r) of the region, the estimates are
parameters of the fast dynamics (they adapt slowly; their only fast effect is that
feedthrough), and the plant sees the feedback

    du/dx |eff = du/dx + c_0 du/dest . dlaw/dx                (1)

so the sampled loop's fast modes are the eigenvalues lambda_j of the n x n matrix

    J_s = df/dx + df/du . du/dx |eff                           (2)

(f the plant's right-hand side, all derivatives by CasADi AD of the derivation's graph,
the one the C is printed from). Sampled with period h, the mode lambda decays when
h^a lambda lies inside the scheme's stability region: |h^a lambda| < R(psi), psi = pi - |arg lambda|
(fogen.fractional.stability.stability_boundary; R is the smaller of the ZOH loop's and the
emitted PECE's). The ratio |h^a lambda| / R(psi) is 1 on the boundary; the check wants it
<= margin at every point. For n = 1 and zero estimates J_s h^a is -(c_1 + slope) h^a:
the rule the boundary layer's `auto` is designed by.

Points: a grid of the state box (estimates at their boxes' centres), random points of the
whole region, the same points moved onto z_n = 0 (where the robust term is steepest), and a
Nelder-Mead search from the worst few. Modes outside the continuous stability sector
(psi >= pi (1 - a/2): the frozen continuous dynamics grow) are counted, not judged. This is
a frozen-coefficient test: a necessary condition for the sampled loop near each point, not
a proof of stability along trajectories (docs/method.md#sampled-data-check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from fogen.codegen.numeric import casadi_function
from fogen.design.derive import Derivation
from fogen.design.model import OperatingRegion
from fogen.fractional import stability

RANDOM_POINTS = 2000         # random points of the whole region
GRID_POINTS = 1000           # at most this many grid points of the state box
SEARCH_STARTS = 3            # Nelder-Mead searches from the worst points
SEARCH_EVALS = 300           # evaluations per search
LATE_TIME = 1e3              # t at which eps(t) = exp(-a t) has reached its floor
SEED = 0
SLOW_MODE = 0.1              # modes with |h^a lambda| below this are not judged (see _ratios)


@dataclass(frozen=True)
class RegionVerdict:
    worst: float                          # max ratio |h^a lambda| / R(psi) over the points
    eigenvalue: complex                   # the mode that gave it
    point: dict[str, float]               # where (states, estimates, r)
    points: int                           # points evaluated
    unjudged: int                         # points with a mode outside the continuous sector
    safe_scale: float                     # largest scaling of the region about its centre that passes
    safe_box: tuple[tuple[str, float, float], ...]   # the state box at that scaling
    h_alpha: float

    def describe(self, margin: float) -> str:
        lam = self.eigenvalue
        at = ", ".join(f"{k} = {v:.4g}" for k, v in self.point.items())
        head = (f"frozen Jacobian of the sampled loop over the region ({self.points} points, grid, random, "
                f"z_n = 0 and local search): worst |h^a lambda|/R(psi) = {self.worst:.4f} "
                f"{'<=' if self.worst <= margin else '>'} {margin:g} for lambda = {lam.real:.4g}"
                f"{lam.imag:+.4g}i (h^a |lambda| = {self.h_alpha * abs(lam):.4g}) at {at}")
        if self.unjudged:
            head += (f"; {self.unjudged} points have a fast mode outside the continuous stability sector "
                     "(not judged: the frozen continuous dynamics grow there)")
        if self.worst <= margin:
            return head
        box = ", ".join(f"{name} in [{lo:.4g}, {hi:.4g}]" for name, lo, hi in self.safe_box)
        return (f"{head}; passes on the region scaled by {self.safe_scale:.3g} about its centre ({box}); "
                "shrink region.x (or the estimates' boxes), lower Gamma_i, c_i or D_max, or shorten h")


class _Loop:
    """J_s (2) and alpha_{n-1} as CasADi functions of one point [x; est; r] and the parameters
    q = [theta; gains] (the true parameters and, with runtime gains, the gains)."""

    def __init__(self, ctrl: Derivation):
        m = ctrl.model
        self.m = m
        n = m.n
        est = [s.symbol for s in m.estimates]
        exprs = [*ctrl.plant_rhs, ctrl.u, *ctrl.adaptive_law,
                 ctrl.virtual_control[n - 1] if n > 1 else m.r]
        f, base = casadi_function(ctrl, exprs)
        index = {s: k for k, s in enumerate(base)}
        self.names = [x.name for x in m.x] + [s.name for s in m.estimates] + ["r"]
        self.parameters = [s.symbol for s in m.theta_slots] + [g.symbol for g in m.gains]
        p = ca.SX.sym("p", len(self.names))
        q = ca.SX.sym("q", len(self.parameters))
        fixed = {m.t: LATE_TIME, m.dr: 0.0, m.d: 0.0}     # eps at its floor, D^a r = 0, d = 0
        args = [ca.SX(fixed.get(s, 0.0)) for s in base]
        for k, s in enumerate([*m.x, *est, m.r]):
            args[index[s]] = p[k]
        for k, s in enumerate(self.parameters):
            if s in index:
                args[index[s]] = q[k]
        u_in = ca.SX.sym("u")                             # the plant's input, a free symbol
        args[index[m.u]] = u_in
        b = ca.vertcat(*args)
        out = f(b)
        u, laws, target = out[n], out[n + 1:n + 1 + len(est)], out[-1]
        xs = ca.vertcat(*[b[index[x]] for x in m.x])
        es = ca.vertcat(*[b[index[e]] for e in est])
        alpha = float(m.alpha)
        h_alpha = float(m.h) ** alpha
        c0 = h_alpha / math.gamma(alpha + 2.0)
        du_dx = ca.jacobian(u, xs) + c0 * ca.jacobian(u, es) @ ca.jacobian(laws, xs)       # (1)
        plant = out[:n]                                   # f(x, u, theta, d), u free
        df_dx = ca.substitute(ca.jacobian(plant, xs), u_in, u)
        df_du = ca.substitute(ca.jacobian(plant, u_in), u_in, u)
        J = df_dx + df_du @ du_dx                                                           # (2)
        self.jacobian = ca.Function("loop_jacobian", [p, q], [ca.vec(J)])
        self.target = ca.Function("z_n_zero", [p, q], [target])
        self.h_alpha = h_alpha

    def parameter_values(self, gains: dict[str, float] | None = None) -> np.ndarray:
        """theta from the simulation section (0 without one); gains at their defaults or `gains`."""
        m = self.m
        theta = m.simulation.theta if m.simulation is not None else (0,) * len(m.theta_slots)
        values = [float(v) for v in theta]
        chosen = gains or {}
        values += [float(chosen.get(g.name, g.default)) for g in m.gains]
        return np.array(values)

    def eigenvalues(self, P: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Eigenvalues of J_s at each column of P (points x n)."""
        n = self.m.n
        N = P.shape[1]
        J = np.asarray(self.jacobian.map(N)(P, np.repeat(q[:, None], N, axis=1))).reshape(n, n, N, order="F")
        return np.linalg.eigvals(np.moveaxis(J, 2, 0))


def _ratios(eig: np.ndarray, h_alpha: float, zoh, pece) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ratio per point, index of its worst mode, point has an unjudged mode). A slow mode
    (|h^a lambda| < SLOW_MODE) is not judged: the scheme follows it closely (R(psi) >= SLOW_MODE
    up to within a few degrees of the sector edge, where the continuous mode itself is on the
    brink), so its fate is the continuous design's (e.g. the plant's own modes where the
    actuator saturates and the loop is open)."""
    psi = math.pi - np.abs(np.angle(eig))
    inside = psi < zoh.edge
    slow = np.abs(eig) * h_alpha < SLOW_MODE
    radius = np.minimum(zoh.radius_at(psi), pece.radius_at(psi))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(inside & ~slow, np.abs(eig) * h_alpha / radius, 0.0)
    ratio = np.where(np.isfinite(ratio), ratio, np.inf)
    return ratio.max(axis=1), ratio.argmax(axis=1), (~inside & ~slow).any(axis=1)


def region_verdict(ctrl: Derivation, margin: float, region: OperatingRegion | None = None,
                   gains: dict[str, float] | None = None, loop: _Loop | None = None) -> RegionVerdict:
    """The frozen-Jacobian test of the module docstring over `region` (default ctrl.model.region),
    at `gains` (runtime-gain builds; default the defaults). `loop`: a _Loop of ctrl to reuse."""
    m = ctrl.model
    loop = loop or _Loop(ctrl)
    q = loop.parameter_values(gains)
    zoh = stability.stability_boundary(float(m.alpha), "zoh")
    pece = stability.stability_boundary(float(m.alpha), "pece")
    region = region or m.region
    lo = np.array([b[0] for b in (*region.x, *region.est, region.r)])
    hi = np.array([b[1] for b in (*region.x, *region.est, region.r)])
    centre = 0.5 * (lo + hi)
    base = _points(loop, q, lo, hi, centre)

    def evaluate(P):
        return _ratios(loop.eigenvalues(P, q), loop.h_alpha, zoh, pece)

    def worst_of(P):
        return float(np.max(evaluate(P)[0])) if P.shape[1] else 0.0

    ratio, _, _ = evaluate(base)
    searched = _local_search(base[:, np.argsort(-ratio)[:SEARCH_STARTS]], lo, hi, lambda P: evaluate(P)[0])
    P = np.hstack([base, searched])
    ratio, mode, unjudged = evaluate(P)
    k = int(np.argmax(ratio))
    worst = float(ratio[k])
    eig = complex(loop.eigenvalues(P[:, k:k + 1], q)[0][mode[k]])
    scale = 1.0
    if worst > margin:                                  # bisection on the scaling about the centre
        low, high = 0.0, 1.0
        for _ in range(14):
            mid = 0.5 * (low + high)
            if worst_of(centre[:, None] + mid * (P - centre[:, None])) <= margin:
                low = mid
            else:
                high = mid
        scale = low
    n = m.n
    box = tuple((x.name, float(centre[i] - scale * (centre[i] - lo[i])), float(centre[i] + scale * (hi[i] - centre[i])))
                for i, x in enumerate(m.x))
    point = {name: float(P[i, k]) for i, name in enumerate(loop.names) if i < n or hi[i] > lo[i]}
    return RegionVerdict(worst, eig, point, int(P.shape[1]), int(unjudged.sum()), scale, box, loop.h_alpha)


def _points(loop: _Loop, q: np.ndarray, lo: np.ndarray, hi: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Columns [x; est; r]: the state grid, random points and their z_n = 0 projections."""
    m = loop.m
    n = m.n
    rng = np.random.default_rng(SEED)
    per_axis = max(2, int(GRID_POINTS ** (1.0 / n)))
    axes = [np.linspace(lo[i], hi[i], per_axis) for i in range(n)]
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(n, -1)
    G = np.repeat(centre[:, None], grid.shape[1], axis=1)
    G[:n] = grid
    R = lo[:, None] + (hi - lo)[:, None] * rng.random((lo.size, RANDOM_POINTS))
    Z = R.copy()
    target = loop.target.map(R.shape[1])(R, np.repeat(q[:, None], R.shape[1], axis=1))
    Z[n - 1] = np.clip(np.asarray(target).ravel(), lo[n - 1], hi[n - 1])
    return np.hstack([G, R, Z])


def _local_search(starts: np.ndarray, lo: np.ndarray, hi: np.ndarray, ratio_of) -> np.ndarray:
    """Nelder-Mead from each start, maximising the ratio inside the box; the best points."""
    from scipy.optimize import minimize

    width = np.where(hi > lo, hi - lo, 1.0)
    found = []
    for k in range(starts.shape[1]):
        def negative(u):
            p = np.clip(lo + u * width, lo, hi)[:, None]
            value = ratio_of(p)[0]
            return -value if np.isfinite(value) else -1e300

        u0 = (starts[:, k] - lo) / width
        res = minimize(negative, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * lo.size,
                       options={"maxfev": SEARCH_EVALS, "xatol": 1e-4, "fatol": 1e-6})
        found.append(np.clip(lo + res.x * width, lo, hi))
    return np.array(found).T if found else np.zeros((lo.size, 0))

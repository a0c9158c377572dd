"""`fogen build`'s self-check: the derivation's partials against CasADi's AD.

Every d alpha_k/d x_j and d alpha_k/d theta_hat_{v,j} of the derivation is a
sympy chain rule through the expression DAG (fogen.design.dag). Here CasADi's
algorithmic differentiation of the graph of alpha_k itself gives the same
derivative by an independent implementation; at a few fixed pseudo-random
points the two must agree to rounding (relative 1e-6 of the larger of the two,
floored at 1e-9 max(1, |alpha_k|), so an error of the chain rule -- O(1) --
cannot hide). Points where a value is not finite (outside the domain of phi or
g) are skipped. Cheap: no finite differences, no C compiler; `fogen verify` is
the full check.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from fogen.codegen.casadi_graph import SympyToCasadi
from fogen.design.derive import Derivation

REL_TOL = 1e-6
POINTS = 4
SEED = 20240607


@dataclass(frozen=True)
class SelfCheck:
    comparisons: int          # scalar comparisons at finite points
    worst: float              # worst relative difference
    where: str                # the worst case
    points: int               # sample points at which everything was finite

    @property
    def passed(self) -> bool:
        return self.worst <= REL_TOL

    def line(self) -> str:
        if self.comparisons == 0:
            return "self-check: no partials to compare" if self.points else \
                "self-check: skipped (no sample point inside the domain of the design; run fogen verify)"
        return (f"self-check: {self.comparisons} partials at {self.points} points agree with CasADi's AD "
                f"(worst relative difference {self.worst:.1e})" if self.passed else
                f"self-check failed: {self.where} (relative difference {self.worst:.1e} > {REL_TOL:g}); "
                "this is a bug in fogen's derivation, nothing was written")


def self_check(ctrl: Derivation, points: int = POINTS, seed: int = SEED) -> SelfCheck:
    m = ctrl.model
    cases = [(k, m.x[j - 1], e, f"d alpha{k}/d x{j}") for (k, j), e in ctrl.dalpha_dx.items()]
    cases += [(k, s, e, f"d alpha{k}/d {s}") for (k, j), vec in ctrl.dalpha_dtheta.items()
              for s, e in zip(m.theta_hat_v[j - 1], vec)]
    if not cases:
        return SelfCheck(0, 0.0, "", points)
    base = sorted(ctrl.dag.base, key=sp.default_sort_key)
    b = ca.SX.sym("b", len(base))
    index = {s: k for k, s in enumerate(base)}
    conv = SympyToCasadi(ctrl.dag, {s: b[k] for k, s in enumerate(base)}, "double")
    alphas = list(ctrl.virtual_control)
    for s in ctrl.dag.needed(alphas + [c[2] for c in cases]):
        conv(s)
    alpha_sx = [conv(a) for a in alphas]
    derived = ca.vertcat(*[conv(c[2]) for c in cases])
    by_ad = ca.vertcat(*[ca.jacobian(alpha_sx[k - 1], b[index[var]]) for k, var, _e, _l in cases])
    probe = ca.Function("self_check", [b], [derived, by_ad, ca.vertcat(*alpha_sx)])
    rng = np.random.default_rng(seed)
    worst, where, count, used = 0.0, "", 0, 0
    for _ in range(points):
        v = rng.uniform(-1.5, 1.5, len(base))
        v[index[m.t]] = rng.uniform(0.0, 3.0)
        for g in m.gains:                 # runtime gains: at their defaults (fogen verify varies them)
            v[index[g.symbol]] = float(g.default)
        d, ad, alpha = (np.array(out).ravel() for out in probe(v))
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(ad)) and np.all(np.isfinite(alpha))):
            continue
        used += 1
        for (k, _var, _e, label), dk, ak in zip(cases, d, ad):
            err = abs(dk - ak) / max(abs(dk), abs(ak), 1e-9 * max(1.0, abs(alpha[k - 1])))
            count += 1
            if err > worst:
                worst, where = err, f"{label}: derivation {dk:.12g}, CasADi AD {ak:.12g}"
    return SelfCheck(count, worst, where, used)

"""The deployable modifications of the design (docs/method.md#deployable-modifications).

None of these is the paper's design; each is off by default, and with all of
them off derive.py builds the paper's controller expression for expression.

    boundary layer   eps(t) = max(e^{-a t}, eps_inf)                         (docs/method.md#boundary-layer)
    D_max            D_bar = min(max(D_hat, 0), D_max) in u; the D_hat law is projected:
                     its positive part is 0 where D_hat >= D_max
                                                                             (docs/method.md#d-max-projection)
    leakage          gain (driving term - sigma w_i est): Gamma_i (phi e_i - sigma w_i th), lambda (e_i - sigma
                     w_i rho), eta (e_n s - sigma w_n D); w_i = 1 (sigma-modification) or |z_i|
                     (e-modification), z_i the error that drives the law     (docs/method.md#leakage)
    dead zone        the z_n-driven laws use z_Delta = z_n - eps sat(z_n/eps)
                     = z_n - min(max(z_n, -eps), eps), zero for |z_n| <= eps  (docs/method.md#dead-zone)

Non-smooth functions appear only through Max, Min, Abs and Heaviside(., 1)
(U(0) = 1), which every stage translates (CasADi fmax/fmin/fabs/>=, the
40-digit reference, the DAG's almost-everywhere derivatives).
"""

from __future__ import annotations

import sympy as sp


def saturate(v: sp.Expr, lower: sp.Expr, upper: sp.Expr) -> sp.Expr:
    """min(max(v, lower), upper): v clamped to [lower, upper]."""
    return sp.Min(sp.Max(v, lower), upper)


def dead_zone_error(z: sp.Expr, eps: sp.Expr) -> sp.Expr:
    """z_Delta = z - eps sat(z/eps) = z - min(max(z, -eps), eps): continuous, 0 for |z| <= eps,
    z -+ eps outside; written without the division by eps."""
    return z - saturate(z, -eps, eps)


def leakage_weight(kind: str, z: sp.Expr) -> sp.Expr:
    """w of the leakage term -sigma w est: 1 (sigma-modification) or |z| (e-modification)."""
    return sp.Integer(1) if kind == "sigma" else sp.Abs(z)


def projected(law: sp.Expr, estimate: sp.Symbol, upper: sp.Expr) -> sp.Expr:
    """The law with its positive part switched off at estimate >= upper (U(0) = 1: on at the
    boundary itself). The D_hat law needs no switch at 0: eta e_n s(z_n) >= 0 and the leakage
    -sigma w D_hat >= 0 wherever D_hat <= 0, so the free law never pushes D_hat below 0."""
    return law - sp.Heaviside(estimate - upper, 1) * sp.Max(law, 0)

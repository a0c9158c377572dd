"""Stage 3: PlantModel -> Derivation (sympy derivation of the paper's design).

The recursion of Li, Wen, Zou, section 3, with the open points of docs/method.md#open-points:

    z_1 = x_1 - r,  z_i = x_i - alpha_{i-1}
    alpha_1 = -c_1 z_1 - phi_1' th_{v,1} + D^a r                                  (eq:eqa1)
    phi_{v,i} = [phi_i; -(d alpha_{i-1}/d x_{i-1}) phi_{i-1}; ...; -(d alpha_{i-1}/d x_1) phi_1]
    zeta_i = -sum_{j=2..i} (d alpha_{i-1}/d x_{j-1}) x_j
             -sum_{j=1..i-1} (d alpha_{i-1}/d th_{v,j})' D^a th_{v,j}               (eq:eqzder_vars)
    alpha_i = -z_{i-1} - c_i z_i - phi_{v,i}' th_{v,i} - zeta_i - rho_{i-1}       (eq:eqai)
    u = [-z_{n-1} - c_n z_n - phi_{v,n}' th_{v,n} - s(z_n) D - zeta_n - rho_{n-1}] / g(x)   (eq:equn)
    D^a th_{v,i} = Gamma_i z_i phi_{v,i},  D^a rho_{i-1} = lambda_{i-1} z_i,
    D^a D = eta z_n s(z_n)                                                       (eq:eqAL_1, eq:eqALi, eq:eqALn)

With chain_rule = "extended" (an option, not the paper's design), zeta_i also
subtracts (d alpha_{i-1}/d rho_hat_j) D^a rho_hat_j and (d alpha_{i-1}/d r) D^a r.

s(z) is the robust term: sg(z, eps) = z / sqrt(z^2 + eps^2) with
eps(t) = exp(-a t) (floored at eps_min when given) for the paper's design, or
one of the robust-term variants sign(z), atan(10 z). Every quantity is a
named intermediate of an ExprDAG (see dag.py), so the derivation scales to
high n.

The deployable modifications (fogen.design.modifications, one class each, with the hooks
this recursion calls; docs/method.md#deployable-modifications), all off by default:

    eps     = max(exp(-a t), eps_inf)                       boundary layer (adaptive: max(exp(-a t), eps_inf D_bar/D_max))
    u       = [... - s(z_n) D_bar ...] / g(x),  D_bar = min(max(D_hat, 0), D_max)
    D^a th_{v,i} = Gamma_i (phi_{v,i} e_i - sigma_theta w_i th_{v,i})
    D^a rho_{i-1} = lambda_{i-1} (e_i - sigma_rho w_i rho_{i-1})
    D^a D   = Proj_[0, D_max](eta (e_n s(z_n) - sigma_D w_n D))
    e_i = z_i, except e_n = z_Delta = z_n - min(max(z_n, -eps), eps) with the dead zone;
    w_i = 1 (sigma-modification) or |z_i| (e-modification).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from fogen.design.dag import ExprDAG
from fogen.design.model import PlantModel
from fogen.design.modifications import BoundaryLayer, DeadZone, Leakage, Projection, Saturation
from fogen.design.vocabulary import ChainRule, Label, OneBased, RobustTerm


@dataclass(frozen=True)
class Derivation:
    """The derived design. Every field is a sympy expression over the DAG's
    base variables and intermediates; `dag.expand` gives the tree form."""

    model: PlantModel
    dag: ExprDAG
    z: OneBased[sp.Expr]                             # z[i] = z_i, i = 1..n
    virtual_control: OneBased[sp.Expr]               # virtual_control[i] = alpha_i, i = 1..n-1
    phi_v: OneBased[sp.ImmutableMatrix]              # phi_v[i] = phi_{v,i}, i = 1..n
    zeta: OneBased[sp.Expr]                          # zeta[i] = zeta_i, i = 2..n
    dalpha_dx: dict[tuple[int, int], sp.Expr]        # (k, j): d alpha_k / d x_j, 1 <= j <= k <= n-1
    dalpha_dtheta: dict[tuple[int, int], sp.ImmutableMatrix]  # (k, j): d alpha_k / d th_{v,j}, j <= k
    adaptive_law: tuple[sp.Expr, ...]                # D^alpha of every estimate, est order
    eps: sp.Expr                                     # epsilon(t)
    robust: sp.Expr                                  # s(z_n)
    u: sp.Expr                                       # the control (eq:equn)
    plant_rhs: tuple[sp.Expr, ...]                   # D^alpha x (eq:eqPro), in x, u, theta, d
    D_used: sp.Expr | None = None                    # the D_hat u uses: D_hat, or D_bar with D_max
    u_free: sp.Expr | None = None                    # with an actuator limit: the control before it (u = sat(u_free))

    @property
    def controller_inputs(self) -> tuple[sp.Symbol, ...]:
        m = self.model
        return (m.t, *m.x, m.r, m.dr, *(s.symbol for s in m.estimates))


def derive(model: PlantModel) -> Derivation:
    m = model
    n = m.n
    est_syms = [s.symbol for s in m.estimates]
    base = frozenset([m.t, *m.x, m.r, m.dr, *est_syms, *(s.symbol for s in m.theta_slots), m.d, m.u,
                      *(g.symbol for g in m.gains)])      # runtime gains: symbols (model.py)
    dag = ExprDAG(base, labels=dict(m.base_labels))

    D_used: sp.Expr = m.D_hat
    if m.D_max is not None:     # the projected value u uses (docs/method.md#d-max-projection)
        D_used = dag.define("D_bar", Projection.clamped(m), Label("D_bar", r"\bar{D}", "projection"))
    eps = dag.define("eps", BoundaryLayer.epsilon(m, D_used), Label("eps", r"\epsilon", "eps"))

    z: list[sp.Expr] = []
    alpha: list[sp.Expr] = []
    phi_v: list[sp.ImmutableMatrix] = []
    zeta: list[sp.Expr] = []
    dalpha_dx: dict[tuple[int, int], sp.Expr] = {}
    dalpha_dtheta: dict[tuple[int, int], sp.ImmutableMatrix] = {}
    theta_law: list[sp.ImmutableMatrix] = []
    u = sp.Integer(0)
    v = None
    s_n = sp.Integer(0)

    def named(name: str, expr, kind: str, latex: str, *index: int) -> sp.Expr:
        return dag.define(name, expr, Label(name, latex, kind, index))

    def named_vector(prefix: str, vec, kind: str, latex: str, i: int) -> sp.ImmutableMatrix:
        """Entries prefix_1.. of a vector; latex has a {k} slot for the entry."""
        return sp.ImmutableMatrix([named(f"{prefix}_{k}", e, kind, latex.format(k=k), i, k)
                                   for k, e in enumerate(vec, start=1)])

    drive = {}   # e_i: the error that drives the step-i laws (z_i; z_Delta at i = n with the dead zone)

    def leak(sigma, i: int, estimate):
        """-sigma w_i est, inside the law's gain (docs/method.md#leakage); 0 without leakage."""
        return -sigma * Leakage.weight(m.leakage_kind, z[i - 1]) * estimate if sigma > 0 else sp.Integer(0)

    def rho_law(i: int) -> sp.Expr:
        """D^a rho_hat_{i-1} = lambda_{i-1} (e_i - sigma_rho w_i rho_hat_{i-1}) (eq:eqALi; leakage)."""
        if m.sigma_rho > 0:
            return m.lam[i - 2] * (drive[i] + leak(m.sigma_rho, i, m.rho_hat[i - 2]))
        return m.lam[i - 2] * drive[i]

    for i in range(1, n + 1):
        th = m.theta_hat_v[i - 1]
        if i == 1:
            z.append(named("z1", m.x[0] - m.r, "z", "z_{1}", 1))
            phi_v.append(named_vector("phiv1", m.phi[0], "phi_v", r"\phi_{{v,1,{k}}}", 1))
            core = -m.c[0] * z[0] - (phi_v[0].T * th)[0] + m.dr               # eq:eqa1
        else:
            a_prev = alpha[i - 2]
            z.append(named(f"z{i}", m.x[i - 1] - a_prev, "z", f"z_{{{i}}}", i))
            for j in range(1, i):
                dalpha_dx[(i - 1, j)] = dag.diff(a_prev, m.x[j - 1])
                dalpha_dtheta[(i - 1, j)] = sp.ImmutableMatrix(
                    [dag.diff(a_prev, s) for s in m.theta_hat_v[j - 1]])
            # phi_j is the top block of the already named phi_{v,j}
            blocks = [m.phi[i - 1]] + [-dalpha_dx[(i - 1, j)] * phi_v[j - 1][:m.p[j - 1], 0]
                                       for j in range(i - 1, 0, -1)]
            phi_v.append(named_vector(f"phiv{i}", sp.ImmutableMatrix.vstack(*blocks), "phi_v",
                                      rf"\phi_{{{{v,{i},{{k}}}}}}", i))
            zeta_i = -sum((dalpha_dx[(i - 1, j - 1)] * m.x[j - 1] for j in range(2, i + 1)), sp.Integer(0))
            zeta_i -= sum(((dalpha_dtheta[(i - 1, j)].T * theta_law[j - 1])[0] for j in range(1, i)),
                          sp.Integer(0))
            if m.chain_rule == ChainRule.EXTENDED:
                # the known terms the paper leaves to rho_{i-1}: D^a rho_hat_j = lambda_j z_{j+1}
                # and D^a r (D^a D^a r is not known: d alpha/d D^a r stays in rho)
                zeta_i -= sum((dag.diff(a_prev, m.rho_hat[j - 1]) * rho_law(j + 1) for j in range(1, i - 1)),
                              sp.Integer(0))
                zeta_i -= dag.diff(a_prev, m.r) * m.dr
            zeta.append(named(f"zeta{i}", zeta_i, "zeta", rf"\zeta_{{{i}}}", i))    # eq:eqzder_vars
            core = (-z[i - 2] - m.c[i - 1] * z[i - 1] - (phi_v[i - 1].T * th)[0]
                    - zeta[i - 2] - m.rho_hat[i - 2])                                 # eq:eqai
        drive[i] = z[i - 1]
        if i == n and m.chi is not None:     # anti-windup: step n works on zbar_n = z_n - chi (docs/method.md#actuator-limits)
            zbar = named("zbar", z[n - 1] - m.chi, "z", rf"\bar{{z}}_{{{n}}}", n)
            drive[i] = zbar
            core = Saturation.corrected_core(m, core, z[n - 1], zbar)
        if i == n and m.dead_zone:
            width = eps if m.dead_zone_width is None else m.dead_zone_width
            drive[i] = named("z_dz", DeadZone.error(drive[n], width), "dead_zone", r"z_{\Delta}", n)
        law_i = m.Gamma[i - 1] * phi_v[i - 1] * drive[i]
        if m.sigma_theta > 0:
            law_i = m.Gamma[i - 1] * (phi_v[i - 1] * drive[i] + sp.ImmutableMatrix([leak(m.sigma_theta, i, s) for s in th]))
        theta_law.append(named_vector(f"law_theta_v{i}", law_i, "law",
                                      rf"D^{{{{\alpha}}}}\hat{{{{\theta}}}}_{{{{v,{i},{{k}}}}}}", i))
        if i < n:
            alpha.append(named(f"alpha{i}", core, "alpha", rf"\alpha_{{{i}}}", i))
        else:
            e_n = z[n - 1] if m.chi is None else zbar      # the error of step n's own dynamics
            s_n = named("s_robust", RobustTerm(m.robust).expression(e_n, eps), "robust", "s")
            u = named("u_ctrl", (core - s_n * D_used) / m.g, "u", "u")                   # eq:equn
            if m.saturation is not None:     # the actuator's limit (docs/method.md#actuator-limits)
                v = u
                u = named("u_sat", Saturation.limited(m, v), "u", r"\operatorname{sat}(u)")

    rho_laws = [named(f"law_rho{i}", rho_law(i + 1), "law", rf"D^{{\alpha}}\hat{{\rho}}_{{{i}}}", i)
                for i in range(1, n)]                                                   # eq:eqALi
    D_law = m.eta * drive[n] * s_n                                                       # eq:eqALn
    if m.sigma_D > 0:
        D_law = m.eta * (drive[n] * s_n + leak(m.sigma_D, n, m.D_hat))
    if m.D_max is not None:     # the free law, then its projection onto [0, D_max]
        D_law = named("law_D_free", D_law, "law_free", r"f_{\hat{D}}")
        D_law = Projection.law(D_law, m.D_hat, m.D_max)
    D_law = named("law_D", D_law, "law", r"D^{\alpha}\hat{D}")
    laws = [e for vec in theta_law for e in vec] + rho_laws + [D_law]
    if m.chi is not None:      # D^a chi = -c_chi chi + g (sat(v) - v): what the actuator did not deliver
        laws.append(named("law_chi", Saturation.auxiliary_law(m, u, v), "law", r"D^{\alpha}\chi"))
    laws = tuple(laws)

    rhs = [m.x[i] + (m.phi[i - 1].T * m.theta[i - 1])[0] for i in range(1, n)]
    rhs.append(m.g * m.u + (m.phi[n - 1].T * m.theta[n - 1])[0] + m.d)                 # eq:eqPro

    return Derivation(
        model=m, dag=dag, z=OneBased(z), virtual_control=OneBased(alpha), phi_v=OneBased(phi_v),
        zeta=OneBased(zeta, first=2), dalpha_dx=dalpha_dx, dalpha_dtheta=dalpha_dtheta,
        adaptive_law=laws, eps=eps, robust=s_n, u=u, plant_rhs=tuple(rhs), D_used=D_used, u_free=v,
    )

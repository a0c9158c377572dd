"""The derivation against the paper's formulas written out by hand."""

import random

import pytest
import sympy as sp

from support.helpers import chain_spec, make_spec
from fogen.design.vocabulary import SmoothSign
from fogen.core.symbols import states


x1, x2 = states(2)


def _values(ctrl, seed=0):
    rng = random.Random(seed)
    m = ctrl.model
    syms = list(ctrl.controller_inputs)
    return {s: sp.Rational(rng.randint(-20, 20), 11) for s in syms} | {m.t: sp.Rational(1, 3)}


def _close(a, b, pt):
    va, vb = sp.N(a.subs(pt), 30), sp.N(b.subs(pt), 30)
    return abs(va - vb) <= 1e-20 * max(1, abs(vb))


def test_first_order_is_the_notes_formula(controller_of):
    """n = 1: u = [-c1 z1 - phi1' th + D^a r - sg(z1, eps) D] / g (docs/method.md#first-order-plants)."""
    spec = make_spec([[x1**3, sp.sin(x1)]], g=2 + x1**2, c=[3], eta=2, a=sp.Rational(1, 2))
    ctrl = controller_of(spec)
    m = ctrl.model
    th = m.theta_hat_v[0]
    z1 = x1 - m.r
    eps = sp.exp(-m.t / 2)
    phi = sp.Matrix([x1**3, sp.sin(x1)])
    u = (-3 * z1 - (phi.T * th)[0] + m.dr - SmoothSign(z1, eps) * m.D_hat) / (2 + x1**2)
    laws = list(phi * z1) + [2 * z1 * SmoothSign(z1, eps)]
    pt = _values(ctrl)
    assert _close(ctrl.dag.expand(ctrl.u), u, pt)
    for got, ref in zip(ctrl.adaptive_law, laws, strict=True):
        assert _close(ctrl.dag.expand(got), ref, pt)
    assert ctrl.virtual_control == () and m.rho_hat == ()


def test_second_order_is_the_paper_formula(controller_of):
    """n = 2, each term of eq:eqa1, eq:eqzder_vars, eq:equn, eq:eqALn by hand."""
    phi1, phi2 = -sp.Rational(2, 5) * x1**2, -x2 / 10 + (x2 - x1**2 / 2) / (1 + x1**4)
    spec = make_spec([[phi1], [phi2]], c=[30, 1], Gamma=[2, 2], lam=[2], eta=4, a=1)
    ctrl = controller_of(spec)
    m = ctrl.model
    th1, th2 = m.theta_hat_v[0][0], m.theta_hat_v[1]
    z1 = x1 - m.r
    a1 = -30 * z1 - phi1 * th1 + m.dr
    z2 = x2 - a1
    law1 = 2 * z1 * phi1
    phiv2 = sp.Matrix([phi2, -sp.diff(a1, x1) * phi1])
    zeta2 = -sp.diff(a1, x1) * x2 - sp.diff(a1, th1) * law1
    sg = SmoothSign(z2, sp.exp(-m.t))
    u = -z1 - 1 * z2 - (phiv2.T * th2)[0] - sg * m.D_hat - zeta2 - m.rho_hat[0]
    laws = [law1] + list(2 * z2 * phiv2) + [2 * z2, 4 * z2 * sg]
    pt = _values(ctrl, 3)
    assert _close(ctrl.dag.expand(ctrl.virtual_control[1]), a1, pt)
    assert _close(ctrl.dag.expand(ctrl.zeta[2]), zeta2, pt)
    assert _close(ctrl.dag.expand(ctrl.u), u, pt)
    for got, ref in zip(ctrl.adaptive_law, laws, strict=True):
        assert _close(ctrl.dag.expand(got), ref, pt)


def test_partials_are_ordinary_partials_of_alpha(controller_of):
    ctrl = controller_of(chain_spec(3))
    m = ctrl.model
    pt = _values(ctrl, 5)
    for (k, j), e in ctrl.dalpha_dx.items():
        ref = sp.diff(ctrl.dag.expand(ctrl.virtual_control[k]), m.x[j - 1])
        assert _close(ctrl.dag.expand(e), ref, pt)
    for (kk, j), vec in ctrl.dalpha_dtheta.items():
        for k, e in enumerate(vec):
            ref = sp.diff(ctrl.dag.expand(ctrl.virtual_control[kk]), m.theta_hat_v[j - 1][k])
            assert _close(ctrl.dag.expand(e), ref, pt)


def test_virtual_controls_depend_on_what_notes_says(controller_of):
    """alpha_{i-1}: x_1..x_{i-1}, th_{v,1..i-1}, rho_{1..i-2}, r, D^a r; never t."""
    ctrl = controller_of(chain_spec(4))
    m = ctrl.model
    for i, a in enumerate(ctrl.virtual_control, start=1):
        allowed = {*m.x[:i], m.r, m.dr, *m.rho_hat[:i - 1]}
        allowed |= {s for v in m.theta_hat_v[:i] for s in v}
        assert ctrl.dag.base_dependencies(a) <= allowed


@pytest.mark.parametrize("robust", ["sign", "atan10"])
def test_robust_variants_change_only_the_robust_term(controller_of, robust):
    phi = [[x1**2], [x2 * x1]]
    base = controller_of(make_spec(phi))
    var = controller_of(make_spec(phi, robust=robust))
    m = base.model
    z2 = base.dag.expand(base.z[2])
    term = {"sign": sp.sign(z2), "atan10": sp.atan(10 * z2)}[robust]
    sg = SmoothSign(z2, sp.exp(-m.t))
    pt = _values(base, 7)
    assert _close(var.dag.expand(var.u), base.dag.expand(base.u) + (sg - term) * m.D_hat, pt)
    assert _close(var.dag.expand(var.adaptive_law[-1]), m.eta * z2 * term, pt)
    for a, b in zip(base.adaptive_law[:-1], var.adaptive_law[:-1]):
        assert _close(var.dag.expand(b), base.dag.expand(a), pt)


def test_eps_min_floors_epsilon(controller_of):
    ctrl = controller_of(make_spec([[x1]], eps_min=sp.Rational(1, 100)))
    eps = ctrl.dag.expand(ctrl.eps)
    t = ctrl.model.t
    assert eps.subs(t, 0) == 1 and eps.subs(t, 100) == sp.Rational(1, 100)


def test_smooth_sign_is_finite_and_odd():
    z, e = sp.symbols("z e", positive=True)
    assert SmoothSign(0, e) == 0
    assert sp.simplify(SmoothSign(z, e).as_explicit() + SmoothSign(-z, e).as_explicit()) == 0
    assert sp.simplify(sp.diff(SmoothSign(z, e), z) - sp.diff(SmoothSign(z, e).as_explicit(), z)) == 0


def test_extended_chain_rule_adds_exactly_the_known_terms(controller_of):
    """chain_rule = extended: zeta_i also subtracts (d alpha/d rho_hat_j) lambda_j z_{j+1}
    and (d alpha/d r) D^a r (docs/method.md#terms-left-to-rho)."""
    paper = controller_of(chain_spec(3))
    ext = controller_of(chain_spec(3, chain_rule="extended"))
    m = paper.model
    pt = _values(paper, 11)
    a2 = paper.dag.expand(paper.virtual_control[2])
    a1 = paper.dag.expand(paper.virtual_control[1])
    # zeta_2: alpha_1 has no rho_hat; only the r term
    assert _close(ext.dag.expand(ext.zeta[2]), paper.dag.expand(paper.zeta[2]) - sp.diff(a1, m.r) * m.dr, pt)
    # alpha_2 of the extended design differs from the paper's, so compare zeta_3 structurally:
    a2e = ext.dag.expand(ext.virtual_control[2])
    z2e = ext.dag.expand(ext.z[2])
    extra = -sp.diff(a2e, m.rho_hat[0]) * m.lam[0] * z2e - sp.diff(a2e, m.r) * m.dr
    assert _close(ext.dag.expand(ext.zeta[3]) - extra,
                  -sum(sp.diff(a2e, m.x[j - 1]) * m.x[j] for j in (1, 2))
                  - sum(sp.diff(a2e, s) * law for s, law in zip(
                      [*m.theta_hat_v[0], *m.theta_hat_v[1]], [ext.dag.expand(e) for e in ext.adaptive_law[:3]])),
                  pt)
    assert not _close(a2e, a2, pt)

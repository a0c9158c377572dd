"""The deployable modifications (docs/method.md#deployable-modifications): each one
written out by hand for n = 1 and n = 2 and compared with the derivation at random
points; verify passes on designs with each of them and catches a wrong modified law;
the defaults are the paper's design; bad input is one located line; the sampled-data
check fails a design that breaks the rule and passes the bundled sampled example."""

from __future__ import annotations

import inspect
import math
import os
import random
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from support.helpers import ALL_MODIFICATIONS, EXAMPLES, ROOT, chain_spec, make_spec, with_modifications, masked
from fogen.checks.sampled_check import check_sampled, sampled_limits
from fogen.checks.verify import check_c, check_identity, check_partials, verify
from fogen.codegen.emit import emit
from fogen.core.errors import SpecError
from fogen.core.symbols import states
from fogen.design.dag import ExprDAG
from fogen.design.derive import derive
from fogen.design.model import build_model
from fogen.design.show import render_latex, render_text
from fogen.design.vocabulary import SmoothSign
from fogen.fractional import stability
from fogen.frontend.spec import load_spec, parse_spec

x1, x2 = states(2)
R = sp.Rational
SAMPLED = EXAMPLES / "paper_second_order_sampled.yaml"
TRACKING = EXAMPLES / "paper_second_order_tracking.yaml"


def _values(ctrl, seed):
    """Exact random controller inputs; t on either side of the layer's corner."""
    rng = random.Random(seed)
    m = ctrl.model
    pt = {s: sp.Rational(rng.randint(-20, 20), 11) for s in ctrl.controller_inputs}
    pt[m.t] = sp.Rational(rng.choice([1, 3, 9]), 3)
    return pt


def _close(a, b, pt):
    va, vb = sp.N(a.subs(pt), 30), sp.N(b.subs(pt), 30)
    return abs(va - vb) <= 1e-20 * max(1, abs(vb))


def _projected(f, D_hat, D_max):
    """The projected D_hat law, written independently as a Piecewise."""
    return f if D_max is None else sp.Piecewise((0, sp.And(D_hat >= D_max, f > 0)), (f, True))


def _sat(v, lo, hi):
    return sp.Piecewise((lo, v < lo), (hi, v > hi), (v, True))


MODS_N1 = {
    "layer": dict(boundary_layer=R(1, 2)),
    "D_max": dict(D_max=1),
    "sigma": dict(sigma_theta=R(1, 10), sigma_D=R(1, 20)),
    "e": dict(sigma_theta=R(1, 10), sigma_D=R(1, 20), kind="e"),
    "dead_zone": dict(boundary_layer=R(1, 2), dead_zone=True),
    "adaptive_layer": dict(boundary_layer=R(1, 2), D_max=1, layer_rule="adaptive", dead_zone=True),
    "all": dict(boundary_layer=R(1, 2), D_max=1, sigma_theta=R(1, 10), sigma_D=R(1, 20), kind="e",
                dead_zone=True),
}


@pytest.mark.parametrize("mod", MODS_N1)
def test_first_order_modifications_by_hand(controller_of, mod):
    """n = 1: u = [-c1 z1 - phi' th + D^a r - sg(z1, eps) D_bar] / g and the modified laws."""
    kw = MODS_N1[mod]
    base = make_spec([[x1**3, sp.sin(x1)]], g=2 + x1**2, c=[3], eta=2, a=R(1, 2))
    ctrl = controller_of(with_modifications(base, **kw))
    m = ctrl.model
    th, D = m.theta_hat_v[0], m.D_hat
    z1 = x1 - m.r
    D_max = kw.get("D_max")
    D_bar = D if D_max is None else _sat(D, 0, D_max)
    eps = sp.exp(-m.t / 2)
    if "boundary_layer" in kw:
        floor = kw["boundary_layer"] * (D_bar / D_max if kw.get("layer_rule") == "adaptive" else 1)
        eps = sp.Piecewise((floor, eps < floor), (eps, True))
    e1 = z1 - _sat(z1, -eps, eps) if kw.get("dead_zone") else z1
    w = sp.Abs(z1) if kw.get("kind") == "e" else 1
    s_th, s_D = kw.get("sigma_theta", 0), kw.get("sigma_D", 0)
    phi = sp.Matrix([x1**3, sp.sin(x1)])
    sg = SmoothSign(z1, eps)
    u = (-3 * z1 - (phi.T * th)[0] + m.dr - sg * D_bar) / (2 + x1**2)
    laws = list(phi * e1 - s_th * w * th) + [_projected(2 * (e1 * sg - s_D * w * D), D, D_max)]
    branches = set()
    for seed in range(12):
        pt = _values(ctrl, seed)
        if seed % 3 == 0:
            pt[D] = R(3, 2)            # above D_max = 1 (the law's sign decides the projection)
        assert _close(ctrl.dag.expand(ctrl.u), u, pt), seed
        for got, ref in zip(ctrl.adaptive_law, laws, strict=True):
            assert _close(ctrl.dag.expand(got), ref, pt), seed
        f = (2 * (e1 * sg - s_D * w * D)).subs(pt)
        branches.add((bool(D_max is not None and pt[D] >= D_max and sp.N(f) > 0), bool(sp.N(e1.subs(pt)) != 0)))
    if D_max is not None:
        assert {b[0] for b in branches} == {True, False}       # the projection was met on and off
    if kw.get("dead_zone"):
        assert {b[1] for b in branches} == {True, False}       # inside and outside the dead zone


MODS_N2 = {
    "all_sigma": dict(boundary_layer=R(1, 3), D_max=1, sigma_theta=R(1, 10), sigma_rho=R(1, 7),
                      sigma_D=R(1, 20), dead_zone=True),
    "all_e": dict(boundary_layer=R(1, 3), D_max=1, sigma_theta=R(1, 10), sigma_rho=R(1, 7),
                  sigma_D=R(1, 20), kind="e", dead_zone=True),
    "leakage_only": dict(sigma_theta=R(1, 10), sigma_rho=R(1, 7)),
}


@pytest.mark.parametrize("mod", MODS_N2)
def test_second_order_modifications_by_hand(controller_of, mod):
    """n = 2, every term by hand: the leaky theta_hat_{v,1} law enters zeta_2 (the chain rule
    substitutes the law the controller runs), z_Delta drives the step-2 laws."""
    kw = MODS_N2[mod]
    phi1, phi2 = -R(2, 5) * x1**2, -x2 / 10 + (x2 - x1**2 / 2) / (1 + x1**4)
    spec = make_spec([[phi1], [phi2]], c=[30, 1], Gamma=[2, 2], lam=[2], eta=4, a=1)
    ctrl = controller_of(with_modifications(spec, **kw))
    m = ctrl.model
    th1, th2, rho, D = m.theta_hat_v[0][0], m.theta_hat_v[1], m.rho_hat[0], m.D_hat
    e_mod = kw.get("kind") == "e"
    s_th, s_rho, s_D = (kw.get(k, 0) for k in ("sigma_theta", "sigma_rho", "sigma_D"))
    z1 = x1 - m.r
    law1 = 2 * (z1 * phi1 - s_th * (sp.Abs(z1) if e_mod else 1) * th1)
    a1 = -30 * z1 - phi1 * th1 + m.dr
    z2 = x2 - a1
    phiv2 = sp.Matrix([phi2, -sp.diff(a1, x1) * phi1])
    zeta2 = -sp.diff(a1, x1) * x2 - sp.diff(a1, th1) * law1
    eps = sp.exp(-m.t)
    if "boundary_layer" in kw:
        eps = sp.Piecewise((kw["boundary_layer"], eps < kw["boundary_layer"]), (eps, True))
    D_max = kw.get("D_max")
    D_bar = D if D_max is None else _sat(D, 0, D_max)
    sg = SmoothSign(z2, eps)
    e2 = z2 - _sat(z2, -eps, eps) if kw.get("dead_zone") else z2
    w2 = sp.Abs(z2) if e_mod else 1
    u = -z1 - z2 - (phiv2.T * th2)[0] - sg * D_bar - zeta2 - rho
    laws = ([law1] + list(2 * (e2 * phiv2 - s_th * w2 * th2))                # Gamma_i (phi e - sigma w th)
            + [2 * (e2 - s_rho * w2 * rho), _projected(4 * (e2 * sg - s_D * w2 * D), D, D_max)])
    for seed in range(8):
        pt = _values(ctrl, seed)
        assert _close(ctrl.dag.expand(ctrl.virtual_control[1]), a1, pt)
        assert _close(ctrl.dag.expand(ctrl.zeta[2]), zeta2, pt)
        assert _close(ctrl.dag.expand(ctrl.u), u, pt)
        for got, ref in zip(ctrl.adaptive_law, laws, strict=True):
            assert _close(ctrl.dag.expand(got), ref, pt)


def test_extended_chain_rule_uses_the_leaky_rho_law(controller_of):
    """chain_rule: extended substitutes D^a rho_hat_1 = lambda_1 (z_2 - sigma_rho w_2 rho_hat_1) into
    zeta_3; alpha_2 has d alpha_2/d rho_hat_1 = -1, so zeta_3 changes by exactly
    -lambda_1 sigma_rho w_2 rho_hat_1 (lambda_1 = 3 here)."""
    plain = controller_of(chain_spec(3, chain_rule="extended", lam=[3, 1]))
    for kind in ("sigma", "e"):
        leaky = controller_of(with_modifications(chain_spec(3, chain_rule="extended", lam=[3, 1]),
                                                 sigma_rho=R(1, 5), kind=kind))
        m = plain.model
        z2 = plain.dag.expand(plain.z[2])
        w2 = sp.Abs(z2) if kind == "e" else 1
        pt = _values(plain, 2)
        assert _close(leaky.dag.expand(leaky.zeta[3]), plain.dag.expand(plain.zeta[3]) - 3 * R(1, 5) * w2 * m.rho_hat[0], pt)


def test_quantities_are_named_and_labelled(controller_of):
    ctrl = controller_of(with_modifications(chain_spec(2), **ALL_MODIFICATIONS))
    kinds = {ctrl.dag.label(s).text: ctrl.dag.label(s).kind for s in ctrl.dag.defs}
    assert kinds["z_dz"] == "dead_zone" and kinds["D_bar"] == "projection" and kinds["law_D_free"] == "law_free"
    assert ctrl.D_used.name == "D_bar"
    text, latex = render_text(ctrl), render_latex(ctrl)
    assert "D_bar = Min(2, Max(0, D))" in text and "z_dz = z2 - Min(eps, Max(-eps, z2))" in text
    assert "# leakage e-modification" in text and "# dead zone" in text and "# D_max = 2" in text
    assert r"\bar{D} &= \min\left(2, \max\left(0, \hat{D}\right)\right)" in latex
    assert r"U\left(\hat{D} - 2\right)" in latex and r"z_{\Delta}" in latex


# -- verify ----------------------------------------------------------------------------

x = states(4)
VERIFIED = {
    "n1_all": lambda: with_modifications(make_spec([[x[0] ** 3, sp.sin(x[0])]], g=2 + x[0] ** 2, name="m1"),
                                         **ALL_MODIFICATIONS),
    "n2_layer_Dmax": lambda: with_modifications(make_spec([[x[0] ** 2], [x[0] * x[1], sp.sin(x[1])]],
                                                          g=1 + x[0] ** 2, name="m2"), boundary_layer=R(1, 5), D_max=3),
    "n2_sigma": lambda: with_modifications(chain_spec(2), sigma_theta=R(1, 10), sigma_rho=R(1, 10), sigma_D=R(1, 10)),
    "n3_e_mod": lambda: with_modifications(chain_spec(3), sigma_theta=R(1, 2), kind="e"),
    "n3_dead_zone": lambda: with_modifications(chain_spec(3), boundary_layer=R(1, 10), dead_zone=True),
    "n4_all_extended": lambda: with_modifications(chain_spec(4, chain_rule="extended"), **ALL_MODIFICATIONS),
}


@pytest.mark.parametrize("design", VERIFIED)
def test_verify_passes_with_modifications(design, controller_of):
    """The derivation's checks pass with every modification. The sampled-data check runs too; on
    these hand-made designs (gains not chosen for h) it may FAIL over the default region, which
    is its verdict on the design, not on the derivation (tests of it: below)."""
    ctrl = controller_of(VERIFIED[design]())
    report = verify(ctrl, emit(ctrl), points=100)
    assert all(c.passed or not c.applicable for c in report.checks[:3]), [c.line() for c in report.checks]
    assert [c.name.split()[0] for c in report.checks] == ["partials", "emitted", "design", "sampled-data"]
    assert report.checks[3].status in ("ok", "WARN", "FAIL", "skip")


def test_verify_float_build_with_every_modification(controller_of):
    ctrl = controller_of(with_modifications(chain_spec(3), **ALL_MODIFICATIONS))
    result = check_c(ctrl, emit(ctrl, "float"), points=50, seed=3)
    assert result.passed, result.line()


def test_partials_skip_only_stencils_across_a_kink(controller_of):
    """With the e-modification alpha_2 carries |z_1| (through the leaky theta_hat_{v,1} law in
    zeta_2): the partials check compares everywhere except where the stencil straddles z_1 = 0."""
    from fogen.checks.verify import _crosses, _switches
    from fogen.codegen.numeric import casadi_function

    ctrl = controller_of(with_modifications(chain_spec(3), sigma_theta=R(1, 2), kind="e"))
    m = ctrl.model
    z1 = m.x[0] - m.r
    switches = _switches(ctrl, list(ctrl.virtual_control))
    assert any(sp.simplify(ctrl.dag.expand(s) - z1) == 0 for s in switches)
    fsw, base = casadi_function(ctrl, switches)
    v = np.zeros(len(base))
    k = base.index(m.x[0])
    v[base.index(m.r)] = 0.3
    for x1_value, crosses in ((0.3 + 5e-4, True), (0.3 + 5e-3, False), (0.3 - 5e-4, True)):
        v[k] = x1_value
        assert _crosses(fsw, v, k, 1e-3, np.sign(np.array(fsw(v)).ravel())) == crosses
    assert check_partials(ctrl, points=200, seed=5).passed
    assert _switches(controller_of(chain_spec(3)), list(controller_of(chain_spec(3)).virtual_control)) == []


SABOTAGE = {   # intermediate -> how to break it (each a different modified quantity)
    "law_theta_v1_1": lambda e: e.subs(R(1, 100), R(1, 90)),              # sigma_theta of a lower step
    "law_theta_v3_1": lambda e: e.subs(R(1, 100), R(1, 90)),              # ... of the last step
    "law_rho2": lambda e: e.subs(R(1, 50), R(1, 45)),                     # sigma_rho
    "law_D_free": lambda e: e.subs(R(1, 200), R(1, 190)),                 # sigma_D
    "law_D": lambda e: e.subs(sp.Integer(2), R(19, 10)),                  # the projection threshold
    "D_bar": lambda e: e.subs(sp.Integer(2), R(19, 10)),                  # the clamp in u
    "z_dz": lambda e: e.xreplace({s: s * R(11, 10) for s in e.free_symbols if s.name == "eps"}),
    "eps": lambda e: e.subs(R(1, 10), R(11, 100)),                        # the boundary layer
}


@pytest.mark.parametrize("target", SABOTAGE)
def test_a_wrong_modified_law_fails_verify(target, controller_of, monkeypatch):
    spec = with_modifications(chain_spec(3), **ALL_MODIFICATIONS)
    assert check_identity(controller_of(spec), points=50, seed=0).passed
    original = ExprDAG.define
    hit = []

    def sabotage(self, name, expr, label=None):
        if name == target:
            broken = SABOTAGE[target](expr)
            assert broken != expr, f"the sabotage of {target} changed nothing"
            hit.append(name)
            expr = broken
        return original(self, name, expr, label)

    monkeypatch.setattr(ExprDAG, "define", sabotage)
    ctrl = controller_of(spec)
    assert hit == [target]
    report = verify(ctrl, emit(ctrl), points=50, seed=0)
    assert not report.passed and not report.checks[2].passed, [c.line() for c in report.checks]


# -- the defaults are the paper's design --------------------------------------------------

def _hashless(code) -> dict[str, str]:
    """The emitted files with the spec and build hashes blanked (they hash the spec text and the model)."""
    out = {}
    for name, text in code.files.items():
        out[name] = masked(name, text).replace(code.build_hash, "<build>").replace(code.manifest.spec_hash, "<spec>")
    return out


def _with_design_lines(lines: str, path=TRACKING, name: str | None = None) -> str:
    text = path.read_text().replace("  a: 1 ", "  a: 1\n" + lines + "\n  #", 1)
    return text.replace("name: paper_second_order_tracking", f"name: {name}") if name else text


def test_explicit_defaults_emit_the_paper_design(controller_of):
    """preset: paper, no layer, zero leakage, no dead zone: the same C as a spec without the keys."""
    plain = parse_spec(TRACKING.read_text(), "t.yaml")
    explicit = parse_spec(_with_design_lines("  preset: paper\n  dead_zone: false\n  leakage:\n"
                                             "    sigma_theta: 0\n    sigma_rho: 0\n    sigma_D: 0\n    kind: sigma"),
                          "t.yaml")
    assert explicit.design == plain.design
    a, b = emit(controller_of(plain)), emit(controller_of(explicit))
    assert _hashless(a) == _hashless(b)


def test_boundary_layer_number_is_the_eps_min_floor(controller_of):
    floor = parse_spec(_with_design_lines("  eps_min: 0.05"), "t.yaml")
    layer = parse_spec(_with_design_lines("  boundary_layer: 0.05"), "t.yaml")
    assert floor.design.eps_min == layer.design.eps_min == R(1, 20) and layer.design.boundary_layer == "fixed"
    a, b = controller_of(floor), controller_of(layer)
    assert a.dag.defs == b.dag.defs and a.adaptive_law == b.adaptive_law and a.u == b.u
    assert [f.instructions for f in emit(a).functions] == [f.instructions for f in emit(b).functions]


def test_defaults_add_no_intermediate(controller_of):
    ctrl = controller_of(chain_spec(3))
    names = {s.name for s in ctrl.dag.defs}
    assert not names & {"D_bar", "z_dz", "law_D_free"} and ctrl.D_used == ctrl.model.D_hat
    assert not ctrl.model.modified


# -- the spec ------------------------------------------------------------------------------

MARK = "#<"


def _error(text: str, key: str, *fragments: str) -> None:
    """The reader, or a modification's rule when the model is built, refuses the text in one line."""
    with pytest.raises(SpecError) as info:
        build_model(parse_spec(text, "plant.yaml"))
    err = info.value
    (line,) = [k for k, row in enumerate(text.splitlines(), start=1) if row.rstrip().endswith(MARK)]
    assert (err.key, err.line) == (key, line), str(err)
    message = str(err)
    assert message.startswith(f"plant.yaml:{line}: {key}: ") and "\n" not in message
    for fragment in fragments:
        assert fragment in message, message


BAD = {
    "unknown preset": ("  preset: deployable  " + MARK, "design.preset", "expected one of paper, sampled"),
    "preset without D_max": ("  preset: sampled  " + MARK, "design.D_max", "preset sampled needs D_max"),
    "D_max zero": ("  D_max: 0  " + MARK, "design.D_max", "must be > 0"),
    "D_max negative": ("  D_max: -3  " + MARK, "design.D_max", "must be > 0"),
    "layer zero": ("  boundary_layer: 0  " + MARK, "design.boundary_layer", "must be > 0"),
    "layer negative": ("  boundary_layer: -0.1  " + MARK, "design.boundary_layer", "must be > 0"),
    "layer word": ("  boundary_layer: wide  " + MARK, "design.boundary_layer", "expected a number"),
    "layer and eps_min": ("  eps_min: 0.01\n  boundary_layer: 0.1  " + MARK, "design.boundary_layer", "not both"),
    "auto without D_max": ("  boundary_layer: auto  " + MARK, "design.boundary_layer", "needs design.D_max"),
    "adaptive without D_max": ("  boundary_layer: adaptive  " + MARK, "design.boundary_layer", "needs design.D_max"),
    "negative sigma": ("  leakage:\n    sigma_D: -0.01  " + MARK, "design.leakage.sigma_D", "must be >= 0"),
    "negative sigma_theta": ("  leakage: {sigma_theta: -1}  " + MARK, "design.leakage.sigma_theta", ">= 0"),
    "unknown leakage kind": ("  leakage:\n    kind: ioannou  " + MARK, "design.leakage.kind", "expected one of sigma, e"),
    "unknown leakage key": ("  leakage:\n    sigma: 0.1  " + MARK, "design.leakage.sigma", "unknown key"),
    # the sigma-modification's own mode past the integrator's limit (Gamma = 2, lambda = 2, eta = 4, h = 0.01)
    "sigma_theta beyond the limit": ("  leakage: {sigma_theta: 1e300}  " + MARK, "design.leakage.sigma_theta",
                                     "lambda* = Gamma(2 + alpha) = 1.9108", "must be below 75.89"),
    "sigma_rho beyond the limit": ("  leakage:\n    sigma_rho: 80  " + MARK, "design.leakage.sigma_rho",
                                   "max lambda_i h^alpha", "must be below 75.89"),
    "sigma_D beyond the limit": ("  leakage:\n    sigma_D: 40  " + MARK, "design.leakage.sigma_D",
                                 "eta h^alpha = 40 x 4", "must be below 37.94"),
    "dead zone without layer": ("  dead_zone: true  " + MARK, "design.dead_zone", "needs a boundary layer"),
    "dead zone not a flag": ("  boundary_layer: 0.1\n  dead_zone: 1  " + MARK, "design.dead_zone", "true or false"),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_modification_is_one_located_line(case):
    lines, key, *fragments = BAD[case]
    _error(_with_design_lines(lines), key, *fragments)


def test_leakage_bound_is_where_the_estimates_stop_decaying(monkeypatch):
    """The leakage's bound on a sigma-modification rate (fogen.design.modifications.leakage.problem:
    sigma lambda_max(Gamma) h^alpha < Gamma(2 + alpha)) is the line between a loop that runs and
    one the leakage alone wrecks: 10 % below it the sampled run stays bounded to t_end, 10 %
    above it (the bound bypassed) it does not. sigma_theta = 1e300 used to be accepted,
    verify passed and every step returned ERR_NONFINITE."""
    import yaml

    import fogen
    import fogen.design.modifications.leakage as leakage
    from fogen.fractional.stability import pece_limit_closed_form

    data = yaml.safe_load(SAMPLED.read_text())
    data["simulation"]["t_end"] = 5
    bound = pece_limit_closed_form(0.95) / (2 * 0.01 ** 0.95)          # Gamma_i = 2 I, h = 0.01
    data["design"]["leakage"] = {"sigma_theta": 0.9 * bound}
    below = fogen.simulate(data)
    assert below.status == "ok" and np.all(np.abs(below.est) < 100), below.summary()
    data["design"]["leakage"] = {"sigma_theta": 1.1 * bound}
    with pytest.raises(SpecError, match="sigma_theta must be below"):
        build_model(fogen.load_spec(data))
    monkeypatch.setattr(leakage, "problem", lambda *args: None)
    above = fogen.simulate(data)
    assert above.status != "ok" and above.t[-1] < 5, above.summary()


def test_leakage_bound_applies_to_the_sigma_modification_with_a_step():
    """kind e: the rate sigma |z_i| depends on the error, no static bound; no sampling period:
    no step to bound."""
    build_model(parse_spec(_with_design_lines("  leakage: {sigma_theta: 1e300, kind: e}"), "t.yaml"))
    text = _with_design_lines("  leakage: {sigma_theta: 1e300}")
    build_model(parse_spec(text[:text.index("simulation:")], "t.yaml"))


def test_preset_sampled_without_D_max_names_the_override():
    """The missing D_max is reported at the preset that asks for it: its YAML line, or, when
    the preset came from an override, that override's origin (as every reader error does)."""
    from fogen.frontend.spec import with_overrides

    with pytest.raises(SpecError) as err:
        with_overrides(load_spec(str(TRACKING)), {"design.preset": "sampled"}, "option --preset")
    assert str(err.value).endswith("design.D_max (option --preset): preset sampled needs D_max, the bound the "
                                   "projection keeps D_hat in (at least the disturbance bound you design for)")


def test_auto_layer_needs_a_sampling_period():
    text = _with_design_lines("  boundary_layer: auto  " + MARK + "\n  D_max: 5")
    text = text[:text.index("simulation:")]
    _error(text, "design.boundary_layer", "needs the sampling period")


def test_auto_layer_needs_room_below_the_limit():
    """k0 h^alpha >= lambda*/2 (h = 0.1, c_1 + c_2 = 31): no layer can help; the error says so."""
    text = _with_design_lines("  preset: sampled\n  D_max: 5\n  boundary_layer: auto  " + MARK)
    _error(text.replace("  h: 0.01 ", "  h: 0.1 "), "design.boundary_layer", "leaves no room", "h = 1/10")


def test_preset_sampled_sets_the_adaptive_layer_and_keys_override_it():
    spec = parse_spec(_with_design_lines("  preset: sampled\n  D_max: 20"), "t.yaml")
    d = build_model(spec)           # the rule's eps_inf is the model's (the spec keeps the rule)
    assert spec.design.boundary_layer == "adaptive" and spec.design.eps_min == 0
    k0, ha = 31.0, 0.01 ** 0.95
    eps_inf = 20 * ha / (stability.DEFAULT_MARGIN * stability.sampled_limit(0.95) - k0 * ha)
    assert d.boundary_layer == "adaptive" and d.D_max == 20 and spec.region.guard
    assert eps_inf <= float(d.eps_min) <= eps_inf * (1 + 1e-2)          # rounded up to 3 digits
    assert (k0 + 20 / float(d.eps_min)) * ha <= stability.DEFAULT_MARGIN * stability.sampled_limit(0.95)
    fixed = build_model(parse_spec(_with_design_lines("  preset: sampled\n  D_max: 20\n  boundary_layer: 0.6"),
                                   "t.yaml"))
    assert fixed.boundary_layer == "fixed" and fixed.eps_min == R(3, 5)


def test_bad_modification_on_the_command_line(tmp_path):
    """fogen build / verify / show: one line, exit 2, nothing written."""
    spec = tmp_path / "bad.yaml"
    spec.write_text(_with_design_lines("  preset: sampled"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for cmd in ("build", "verify", "show"):
        res = subprocess.run([sys.executable, "-m", "fogen", cmd, str(spec)], cwd=tmp_path, capture_output=True,
                             text=True, env=env, timeout=600)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
        assert "bad.yaml:" in lines[0] and "design.D_max" in lines[0]
    assert not (tmp_path / "generated").exists()


# -- the sampled-data check ----------------------------------------------------------------

def test_stability_limits_of_the_emitted_scheme_are_the_closed_forms():
    """lambda* from runs through the emitted integrator and the zero-order hold agree with
    Gamma(2 + alpha) and Gamma(1 + alpha)/(2 eta(-alpha)) (fogen.fractional.stability)."""
    for alpha in (0.5, 0.95, 1.0):
        zoh, pece = sampled_limits(alpha, 0.01, 100.0, 1e-9)
        assert zoh == pytest.approx(stability.zoh_limit_closed_form(alpha), rel=1e-3)
        assert pece == pytest.approx(stability.pece_limit_closed_form(alpha), rel=1e-3)


def test_onset_time_is_where_the_gain_meets_the_limit():
    lam, k0, ha, a = 1.8611, 31.0, 0.01 ** 0.95, 1.0
    for D in (0.5, 1.0, 20.0):
        t = stability.onset_time(0.95, 0.01, D, a, k0, limit=lam)
        assert (k0 + D * math.exp(a * t)) * ha == pytest.approx(lam, rel=1e-12)
    assert stability.onset_time(0.95, 0.01, 1.0, a, 200.0, limit=lam) == 0.0


def test_sampled_check_warns_on_the_paper_design(controller_of):
    result = check_sampled(controller_of(load_spec(str(TRACKING))))
    assert result.status == "WARN" and result.passed
    lam = float(result.message.split("lambda* = ")[1].split()[0])
    t_star = stability.onset_time(0.95, 0.01, 1.0, 1.0, 31.0, limit=lam)
    assert f"{t_star:.3g} s for D_hat = 1" in result.message and result.line().startswith("WARN")


def test_sampled_check_fails_a_design_that_breaks_the_rule(controller_of):
    spec = parse_spec(_with_design_lines("  boundary_layer: 0.05\n  D_max: 20"), "t.yaml")
    result = check_sampled(controller_of(spec))
    assert result.status == "FAIL" and not result.passed and result.worst > result.tol
    ctrl = controller_of(spec)
    assert not verify(ctrl, emit(ctrl), points=20).passed


def test_sampled_check_passes_the_bundled_sampled_example(controller_of):
    ctrl = controller_of(load_spec(str(SAMPLED)))
    result = check_sampled(ctrl)
    assert result.status == "ok" and result.worst <= result.tol, result.line()
    report = verify(ctrl, emit(ctrl), points=100)
    assert report.passed, [c.line() for c in report.checks]


def test_adaptive_layer_keeps_the_slope_bound(controller_of):
    """boundary_layer: adaptive, eps = max(e^{-a t}, eps_inf D_bar/D_max): the same eps_inf as auto, so
    the slope D_bar/eps <= D_max/eps_inf for every D_hat; verify (with the sampled check) passes."""
    auto = parse_spec(_with_design_lines("  preset: sampled\n  D_max: 20"), "t.yaml")
    spec = parse_spec(_with_design_lines("  preset: sampled\n  D_max: 20\n  boundary_layer: adaptive"), "t.yaml")
    assert spec.design.boundary_layer == "adaptive" and build_model(spec).eps_min == build_model(auto).eps_min > 0
    ctrl = controller_of(spec)
    eps = ctrl.dag.expand(ctrl.eps)
    m = ctrl.model
    for D_hat in (0, 1, 7, 20, 30):
        for t in (0, 1, 10):
            value = float(eps.subs({m.D_hat: D_hat, m.t: t}))
            D_bar = min(D_hat, 20)
            assert value == pytest.approx(max(math.exp(-t), float(m.eps_min) * D_bar / 20), rel=1e-15)
            assert D_bar / value <= 20 / float(m.eps_min) * (1 + 1e-15)
    report = verify(ctrl, emit(ctrl), points=50)
    assert report.passed and report.checks[3].status == "ok", [c.line() for c in report.checks]


def test_sampled_check_without_D_max_warns_with_the_critical_D(controller_of):
    ctrl = controller_of(parse_spec(_with_design_lines("  boundary_layer: 0.1"), "t.yaml"))
    result = check_sampled(ctrl)
    assert result.status == "WARN" and "give design.D_max" in result.message
    m = ctrl.model
    lam = min(sampled_limits(m.alpha, m.h, m.horizon, m.tol))
    ha = 0.01 ** 0.95
    assert f"lambda* once D_hat > {(lam - 31 * ha) * 0.1 / ha:.4g}" in result.message


# -- the long run (needs the sampled simulation mode) ---------------------------------------------

def _has_sampled_mode() -> bool:
    from fogen.simulation.simulate import simulate
    return "mode" in inspect.signature(simulate).parameters


@pytest.mark.skipif(not _has_sampled_mode(), reason="fogen.simulation.simulate has no mode='sampled' yet")
def test_sampled_preset_stays_bounded_for_1e4_seconds(controller_of):
    """The bundled sampled example, u held between samples, 10^4 s: the run does not stop, the
    estimates stay finite, the stored D_hat stays in [0, D_max] (the step projects it through its
    history, docs/method.md#d-max-projection), and z_1 stays small over the last quarter."""
    from fogen.frontend.spec import simulation_overrides
    from fogen.simulation.simulate import simulate

    spec = simulation_overrides(load_spec(str(SAMPLED)), t_end=10_000)
    ctrl = controller_of(spec)
    # the rows at the samples (the estimates change only there): 10^6 rows instead of 10^7
    res = simulate(ctrl, emit(ctrl), mode="sampled", substeps=10, t_end=1e4, progress=False, samples_only=True)
    assert res.stopped is None and res.t[-1] == pytest.approx(1e4) and len(res.t) == 10**6 + 1
    m = ctrl.model
    D_max = float(m.D_max)
    D = res.column("D")
    assert 0.0 <= D.min() and D.max() <= D_max
    for s in m.estimates:
        assert np.all(np.isfinite(res.column(s.name)))
    quarter = res.t >= 0.75 * 1e4
    assert np.abs(res.column("z1")[quarter]).max() < 0.05


# -- the sampled-data check over the operating region (fogen.checks.loop_jacobian) -------------------

def test_stability_boundary_meets_the_real_axis_at_the_closed_forms():
    for alpha in (0.5, 0.95):
        zoh = stability.stability_boundary(alpha, "zoh")
        pece = stability.stability_boundary(alpha, "pece")
        assert zoh.radius[0] == pytest.approx(stability.zoh_limit_closed_form(alpha), rel=2e-3)
        assert pece.radius[0] == pytest.approx(stability.pece_limit_closed_form(alpha), rel=2e-3)
        assert zoh.edge == pytest.approx(math.pi * (1 - alpha / 2))
        assert zoh.radius_at(zoh.edge + 1e-9) == 0.0 and all(r > 0 for r in zoh.radius)


def test_boundary_radius_is_where_the_complex_run_stops_decaying():
    """Independent of the multisection: runs just inside and just outside R(psi) at one angle."""
    b = stability.stability_boundary(0.95, "zoh")
    psi = b.psi[6]
    for factor, grows in ((0.97, False), (1.03, True)):
        w = np.array([-factor * b.radius[6] * np.exp(1j * psi)])
        assert bool(stability.grows(stability._complex_runs("zoh", 0.95, w, 2048))[0]) is grows


def test_loop_jacobian_of_a_first_order_plant_is_the_closed_form():
    """n = 1, g constant: J_s = phi_x' theta - c1 - D_hat/eps - c0 phi' Gamma phi (the corrector's
    feedthrough, c0 = h^a/Gamma(a + 2)) at z1 = x1 - r = 0 (sg'(0) = 1/eps) and theta_hat = 0."""
    from fogen.checks.loop_jacobian import _Loop

    text = (EXAMPLES / "first_order.yaml").read_text()
    spec = parse_spec(text.replace("\ndesign:\n", "\ndesign:\n  boundary_layer: 0.2\n  D_max: 3\n", 1), "f.yaml")
    ctrl = derive(build_model(spec))
    m = ctrl.model
    loop = _Loop(ctrl)
    x1 = m.x[0]
    phi = np.array([float(e.subs(x1, 0.7)) for e in m.phi[0]])
    dphi = np.array([float(sp.diff(e, x1).subs(x1, 0.7)) for e in m.phi[0]])
    theta = np.array([float(v) for v in m.simulation.theta])
    Gamma = np.array(m.Gamma[0].tolist(), dtype=float)
    c0 = float(m.h) ** float(m.alpha) / math.gamma(float(m.alpha) + 2)
    for D in (0.0, 1.5, 3.0):
        est = [0.0] * (m.n_est - 1) + [D]
        (lam,) = loop.eigenvalues(np.array([[0.7, *est, 0.7]]).T, loop.parameter_values())[0]   # x1 = r
        expected = dphi @ theta - float(m.c[0]) - D / 0.2 - c0 * phi @ Gamma @ phi
        assert lam.real == pytest.approx(expected, rel=1e-12) and lam.imag == 0


def test_region_check_passes_the_bundled_sampled_example_and_fails_where_it_diverges(controller_of):
    """Example 1 with the sampled preset: ok on its (default) region; with region.x = [-3, 3]^2,
    which holds x0 = (3, 0) where the sampled loop diverges in 0.03 s, FAIL, with a safe scaling
    that leaves x1 = 3 out."""
    ok = check_sampled(controller_of(load_spec(str(SAMPLED))))
    assert ok.status == "ok" and ok.worst <= 0.5
    wide = SAMPLED.read_text().replace("\ndesign:\n", "\nregion:\n  x: [[-3, 3], [-3, 3]]\ndesign:\n", 1)
    result = check_sampled(controller_of(parse_spec(wide, "wide.yaml")))
    assert result.status == "FAIL" and result.worst > 0.5
    scale = float(result.message.split("scaled by ")[1].split()[0])
    assert 0.2 < scale < 1.0 and 3 * scale < 3
    assert "x1 in [" in result.message


def test_region_check_fails_a_third_order_chain_the_gain_rule_passed(controller_of):
    """c = (20, 6, 3), preset sampled, D_max 5: (k0 + D_max/eps_inf) h^a = lambda*/2 by the auto rule,
    but the estimates' feedthrough through phi_{v,3} makes the loop's fast mode leave the region."""
    text = """name: third
alpha: 0.95
phi: [["x1**2"], ["x1*x2"], ["x3 + x1**2"]]
g: "1"
design: {c: [20, 6, 3], Gamma: [1, 1, 1], lambda: [1, 1], eta: 1, a: 1, preset: sampled, D_max: 5}
simulation: {theta: [[1], [1], [1]], d: "0.5*sin(t)", r: "0", x0: [0.5, 0, 0], t_end: 20, h: 0.01}
"""
    result = check_sampled(controller_of(parse_spec(text, "third.yaml")))
    assert result.status == "FAIL", result.line()


def test_each_modification_holds_its_keys_rule_gains_and_anchor():
    """fogen.design.modifications: every class names spec keys the reader accepts, model fields as
    its gains, its section of docs/method.md (test_method_doc checks the anchor resolves); the
    fields the rules set are model fields, each set by one modification, and together they are
    every field the model's modifications have (the reader only parses them)."""
    import dataclasses

    from fogen.design.model import GAIN_FIELDS, PlantModel
    from fogen.design.modifications import MODIFICATIONS, model_fields
    from fogen.frontend import schema

    known = ({f"design.{k}" for k in schema._DESIGN_KEYS + schema._DESIGN_OPTIONAL}
             | {f"design.leakage.{k}" for k in schema._LEAKAGE_OPTIONAL}
             | {f"actuator.{k}" for k in schema._ACTUATOR_KEYS + schema._ACTUATOR_OPTIONAL}
             | {f"simulation.noise.{k}" for k in schema._NOISE_OPTIONAL})
    fields = {f.name for f in dataclasses.fields(PlantModel)}
    spec = load_spec(str(SAMPLED))
    seen: dict[str, str] = {}
    for mod in MODIFICATIONS:
        assert mod.spec_keys and set(mod.spec_keys) <= known, mod.kind
        assert set(mod.gain_fields) <= fields & set(GAIN_FIELDS), mod.kind
        assert mod.anchor.startswith("docs/method.md#"), mod.kind
        for name in mod.fields(spec):
            assert name in fields and name not in seen, (mod.kind, name, seen.get(name))
            seen[name] = mod.kind
    assert set(model_fields(spec)) == set(seen)
    assert {f for mod in MODIFICATIONS for f in mod.gain_fields} == set(GAIN_FIELDS) - {"c", "Gamma", "lam", "eta", "a"}

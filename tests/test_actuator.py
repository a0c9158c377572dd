"""Actuator limits, the anti-windup auxiliary system and the region guard (docs/method.md#actuator-limits,
docs/method.md#region-guard): the derivation against hand-written formulas for n = 1 and 2, the
design identity with the auxiliary term (and its mutation caught), |u| <= u_max in simulation,
the guard's status and frozen estimates in the emitted C against a Python twin, bad input."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from support.helpers import EXAMPLES, ROOT
from fogen.checks.verify import check_c, check_identity, check_partials
from fogen.codegen.emit import emit
from fogen.core.errors import SpecError
from fogen.design.derive import derive
from fogen.design.model import build_model
from fogen.design.vocabulary import SmoothSign
from fogen.frontend.spec import parse_spec

SAMPLED = (EXAMPLES / "paper_second_order_sampled.yaml").read_text()
FIRST = (EXAMPLES / "first_order.yaml").read_text()


def with_actuator(text: str, u_max="3.5", extra_design: str = "", rate: str | None = None) -> str:
    actuator = f"actuator:\n  u_max: {u_max}\n" + (f"  rate_max: {rate}\n" if rate else "")
    text = text.replace("\nsimulation:\n", f"\n{actuator}simulation:\n", 1)
    if extra_design:
        text = text.replace("\ndesign:\n", f"\ndesign:\n{extra_design}", 1)
    return text


def _values(ctrl, exprs, points):
    """The expanded expressions at random points of the controller inputs (exact sympy subs)."""
    expanded = [ctrl.dag.expand(e) for e in exprs]
    out = []
    for pt in points:
        out.append([complex(sp.N(e.xreplace(pt), 30)).real for e in expanded])
    return np.array(out)


def _points(m, count=6, seed=0):
    rng = np.random.default_rng(seed)
    syms = [m.t, *m.x, m.r, m.dr, *(s.symbol for s in m.estimates)]
    points = []
    for _ in range(count):
        pt = {s: sp.Float(rng.uniform(-1, 1), 30) for s in syms}
        pt[m.t] = sp.Float(rng.uniform(0, 3), 30)
        pt[m.D_hat] = sp.Float(rng.uniform(0, 4), 30)
        points.append(pt)
    return points


def test_auxiliary_system_n1_by_hand():
    spec = parse_spec(with_actuator(FIRST, "2", "  preset: sampled\n  D_max: 3\n"), "first.yaml")
    m = build_model(spec)
    ctrl = derive(m)
    assert m.saturation == "auxiliary" and m.chi is not None and m.aux_gain == m.c[0]
    x1, r, dr, t = m.x[0], m.r, m.dr, m.t
    chi, D = m.chi, m.D_hat
    th = m.theta_hat_v[0]
    phi = m.phi[0]
    z1 = x1 - r
    zbar = z1 - chi
    eps = sp.Max(sp.exp(-m.a * t), m.eps_min * sp.Min(sp.Max(D, 0), m.D_max) / m.D_max)
    D_bar = sp.Min(sp.Max(D, 0), m.D_max)
    s = SmoothSign(zbar, eps)
    v = (-m.c[0] * zbar - (phi.T * th)[0] + dr - m.aux_gain * chi - D_bar * s) / m.g
    u = sp.Min(sp.Max(v, -m.u_max), m.u_max)
    laws = [*(m.Gamma[0] * phi * zbar), None, -m.aux_gain * chi + m.g * (u - v)]
    pts = _points(m)
    got = _values(ctrl, [ctrl.u, ctrl.adaptive_law[0], ctrl.adaptive_law[1], ctrl.adaptive_law[-1]], pts)
    want = np.array([[complex(sp.N(e.xreplace(pt), 30)).real for e in (u, laws[0], laws[1], laws[-1])]
                     for pt in pts])
    np.testing.assert_allclose(got, want, rtol=1e-20, atol=1e-25)
    assert [s.name for s in m.estimates][-1] == "chi"


def test_auxiliary_system_n2_by_hand():
    spec = parse_spec(with_actuator(SAMPLED), "ex1.yaml")
    m = build_model(spec)
    ctrl = derive(m)
    chi = m.chi
    z1, z2 = ctrl.z[1], ctrl.z[2]
    zbar = z2 - chi
    D_bar = sp.Min(sp.Max(m.D_hat, 0), m.D_max)
    s = SmoothSign(zbar, ctrl.eps)
    th2 = m.theta_hat_v[1]
    v = (-z1 - m.c[1] * zbar - (ctrl.phi_v[2].T * th2)[0] - ctrl.zeta[2] - m.rho_hat[0]
         - m.aux_gain * chi - D_bar * s) / m.g
    u = sp.Min(sp.Max(v, -m.u_max), m.u_max)
    hand = [u, *(m.Gamma[1] * ctrl.phi_v[2] * zbar), m.lam[0] * zbar, -m.aux_gain * chi + m.g * (u - v)]
    names = [s.name for s in m.estimates]
    derived = [ctrl.u, ctrl.adaptive_law[names.index("theta_v2_1")], ctrl.adaptive_law[names.index("theta_v2_2")],
               ctrl.adaptive_law[names.index("rho1")], ctrl.adaptive_law[names.index("chi")]]
    pts = _points(m, seed=1)
    np.testing.assert_allclose(_values(ctrl, derived, pts), _values(ctrl, hand, pts), rtol=1e-20, atol=1e-25)


@pytest.mark.parametrize("saturation", ["auxiliary", "clip"])
def test_verify_checks_the_saturated_designs(saturation):
    text = with_actuator(SAMPLED, extra_design=f"  saturation: {saturation}\n")
    ctrl = derive(build_model(parse_spec(text, "ex1.yaml")))
    assert ctrl.model.saturation == saturation
    for result in (check_partials(ctrl, 30, 1), check_c(ctrl, emit(ctrl), 30, 2), check_identity(ctrl, 60, 3)):
        assert result.passed, result.line()
    float_check = check_c(ctrl, emit(ctrl, "float"), 30, 4)
    assert float_check.passed, float_check.line()


def test_a_mutated_auxiliary_system_fails_the_identity():
    ctrl = derive(build_model(parse_spec(with_actuator(SAMPLED), "ex1.yaml")))
    m = ctrl.model
    k = [s.name for s in m.estimates].index("chi")
    laws = list(ctrl.adaptive_law)
    laws[k] = laws[k] + 2 * m.aux_gain * m.chi            # -c chi -> +c chi
    mutated = dataclasses.replace(ctrl, adaptive_law=tuple(laws))
    assert check_identity(ctrl, 40, 5).passed
    assert not check_identity(mutated, 40, 5).passed


def test_preset_sampled_defaults():
    spec = parse_spec(with_actuator(SAMPLED), "ex1.yaml")
    assert spec.design.boundary_layer == "adaptive" and spec.design.saturation == "auxiliary"
    assert spec.region.guard
    plain = parse_spec(with_actuator((EXAMPLES / "paper_second_order.yaml").read_text()), "p.yaml")
    assert plain.design.saturation == "clip" and not plain.region.guard


def test_sampled_runs_respect_u_max_and_rate_max():
    from fogen.simulation.simulate import simulate

    text = with_actuator(SAMPLED, u_max="2", rate="50").replace("  t_end: 40 ", "  t_end: 8 ")
    ctrl = derive(build_model(parse_spec(text, "ex1.yaml")))
    res = simulate(ctrl, emit(ctrl), mode="sampled", progress=False)
    u = res.column("u")
    assert np.abs(u).max() <= 2.0 and np.abs(u).max() == pytest.approx(2.0)       # the limit is reached
    du = np.abs(np.diff(u))
    assert du.max() <= 50 * 0.01 * (1 + 1e-12)


def test_region_guard_reports_and_freezes_the_estimates(tmp_path):
    """Outside region.x the step returns OUT_OF_REGION, u is the control law's at the frozen
    estimates, and the estimates equal the previous sample's (through the history: they stay
    put at the next sample inside the region too, apart from the law's own change)."""
    from fogen.api import build

    text = SAMPLED.replace("\ndesign:\n", "\nregion:\n  x: [[-1, 1], [-1, 1]]\ndesign:\n", 1)
    b = build(parse_spec(text, "ex1.yaml"))
    ctl = b.controller(raise_on_error=False)
    codes = b.code.manifest.status
    assert codes["OUT_OF_REGION"] == 7
    x_in, x_out = np.array([0.5, -0.2]), np.array([1.4, -0.2])
    statuses, ests = [], []
    for k, x in enumerate([x_in] * 5 + [x_out] * 4 + [x_in] * 3):
        ctl.step(k * 0.01, x, 0.0, 0.0)
        statuses.append(ctl.status)
        ests.append(ctl.estimate_vector())
    assert statuses == ["OK"] * 5 + ["OUT_OF_REGION"] * 4 + ["OK"] * 3
    for k in range(5, 9):
        np.testing.assert_array_equal(ests[k], ests[4])            # frozen while outside
    assert not np.array_equal(ests[10], ests[4])                   # adapting again inside


@pytest.mark.parametrize("edit, key, message", [
    (lambda t: with_actuator(t, u_max="0"), "actuator.u_max", "must be > 0"),
    (lambda t: with_actuator(t, u_max="-1"), "actuator.u_max", "must be > 0"),
    (lambda t: with_actuator(t, rate="0"), "actuator.rate_max", "must be > 0"),
    (lambda t: with_actuator(t, extra_design="  saturation: windup\n"), "design.saturation", "one of clip, auxiliary"),
    (lambda t: t.replace("\ndesign:\n", "\ndesign:\n  saturation: auxiliary\n", 1), "design.saturation",
     "needs the actuator's limit"),
    (lambda t: t.replace("\ndesign:\n", "\ndesign:\n  aux_gain: 2\n", 1), "design.aux_gain", "needs design.saturation"),
    (lambda t: t.replace("\ndesign:\n", "\nregion:\n  x: [[0.2, 2], [-2, 2]]\ndesign:\n", 1), "simulation.r",
     "x1 tracks r"),
    (lambda t: t.replace("\ndesign:\n", "\nregion:\n  x: [[1, -1], [-2, 2]]\ndesign:\n", 1), "region.x[0]",
     "lo < hi"),
])
def test_bad_actuator_and_region_input(tmp_path, edit, key, message):
    path = tmp_path / "bad.yaml"
    path.write_text(edit(SAMPLED))
    with pytest.raises(SpecError) as err:
        parse_spec(path.read_text(), str(path))
    assert key in str(err.value) and message in str(err.value)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    res = subprocess.run([sys.executable, "-m", "fogen", "build", str(path), "-o", str(tmp_path / "out")],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()

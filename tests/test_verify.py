"""`verify` passes on correct designs and fails on each kind of corruption."""

import dataclasses

import pytest
import sympy as sp

from support.helpers import EXAMPLES, chain_spec, make_spec
from fogen.codegen.emit import emit
from fogen.core.symbols import states
from fogen.checks.verify import check_c, check_identity, check_partials, verify


x = states(4)

PLANTS = {
    "n1_vector": lambda: make_spec([[x[0] ** 3, sp.sin(x[0])]], g=2 + x[0] ** 2, name="n1"),
    "n2_gain": lambda: make_spec([[x[0] ** 2], [x[0] * x[1], sp.sin(x[1])]], g=1 + x[0] ** 2, name="n2"),
    "n3_chain": lambda: chain_spec(3),
    "n4_chain_extended": lambda: chain_spec(4, chain_rule="extended"),
    "n4_vector": lambda: make_spec(
        [[x[0], sp.sin(x[0])], [x[0] * x[1], sp.cos(x[1]) - 1], [x[2] ** 2 / (1 + x[0] ** 2)],
         [x[3] * x[0], sp.tanh(x[2]), sp.Integer(1)]], g=2 + sp.cos(x[0]), name="n4"),
}


@pytest.mark.parametrize("plant", PLANTS)
def test_verify_passes(plant, controller_of):
    ctrl = controller_of(PLANTS[plant]())
    report = verify(ctrl, emit(ctrl), points=100)
    assert report.passed, [c.line() for c in report.checks]
    assert all(c.count >= 100 or c.count == 0 for c in report.checks)


def test_verify_float_build(controller_of):
    ctrl = controller_of(chain_spec(2))
    result = check_c(ctrl, emit(ctrl, "float"), points=50, seed=3)
    assert result.passed, result.line()


def test_a_wrong_partial_is_caught(controller_of):
    ctrl = controller_of(chain_spec(3))
    bad = dict(ctrl.dalpha_dx)
    bad[(2, 1)] = bad[(2, 1)] * (1 + sp.Rational(1, 10**5))
    result = check_partials(dataclasses.replace(ctrl, dalpha_dx=bad), points=20, seed=0)
    assert not result.passed and "alpha2/d x1" in result.where


def test_wrong_c_is_caught(controller_of):
    ctrl = controller_of(chain_spec(2))
    code = emit(ctrl)
    text = code.files["chain2.c"]
    first_const = text.index("(-2.0)")            # the literal -c_1 in control_law (negative literals in parens)
    corrupted = text[:first_const] + "(-2.0000001)" + text[first_const + len("(-2.0)"):]
    bad = dataclasses.replace(code, files=dict(code.files, **{"chain2.c": corrupted}))
    assert not check_c(ctrl, bad, points=10, seed=0).passed


def test_a_wrong_zeta_breaks_the_identity(controller_of, monkeypatch):
    """Drop the theta_hat_{v,1} term of zeta_3: the identity must fail."""
    from fogen.design.dag import ExprDAG

    assert check_identity(controller_of(chain_spec(3)), points=20, seed=0).passed
    original = ExprDAG.define

    def sabotage(self, name, expr, label=None):
        if name == "zeta3":
            expr = expr.subs({s: 0 for s in self.defs if s.name.startswith("law_theta_v1")})
        return original(self, name, expr, label)

    monkeypatch.setattr(ExprDAG, "define", sabotage)
    broken = controller_of(chain_spec(3))
    assert not check_identity(broken, points=20, seed=0).passed


#: the bundled examples whose closed-loop run FAILs: from the corners of the region, the paper's
#: design sampled at the example's h diverges within a few samples (docs/method.md#closed-loop-run)
CLOSED_LOOP_FAILS = {"chua_hartley", "fourth_order_vector"}


@pytest.mark.parametrize("example", ["paper_second_order", "chua_hartley", "first_order",
                                     "fourth_order_vector", "nonconstant_gain", "paper_second_order_sampled"])
def test_verify_on_the_bundled_examples(example):
    """Every pointwise check passes (a WARN passes); the spec's own closed-loop run passes, except
    where the sampled loop diverges from a corner of the region (a finding, not hidden)."""
    from fogen.codegen.pipeline import Build
    from fogen.frontend.spec import load_spec

    b = Build(load_spec(str(EXAMPLES / f"{example}.yaml")))
    report = verify(b.derivation, b.code, points=100, build=b)
    *pointwise, closed = report.checks
    assert all(c.passed or not c.applicable for c in pointwise) and closed.name.startswith("closed-loop run"), \
        [c.line() for c in report.checks]
    if example in CLOSED_LOOP_FAILS:
        assert closed.status == "FAIL" and "from the corner x(0)" in closed.message and not report.passed
    else:
        assert closed.passed and report.passed, closed.line()


def _sampled(overrides: dict):
    """The sampled example with spec overrides (an actuator, a region, t_end)."""
    from fogen.frontend.spec import load_spec, with_overrides

    return with_overrides(load_spec(str(EXAMPLES / "paper_second_order_sampled.yaml")), overrides)


def test_closed_loop_run_fails_where_the_spec_s_own_loop_diverges():
    """u_max = 1 below |d| = |sin t + cos t| <= 1.41: the loop diverges at t = 11.8 s while every
    check at points of the region passes (this verdict was "all checks passed"); u_max = 3: the
    spec's run stays bounded, the one from the corner (-1.5, -1.5) diverges."""
    from fogen.checks.closed_loop import check_closed_loop
    from fogen.checks.sampled_check import check_sampled
    from fogen.codegen.pipeline import Build

    b = Build(_sampled({"actuator": {"u_max": 1}, "simulation.t_end": 100}))
    check = check_closed_loop(b)
    assert check.status == "FAIL" and not check.passed
    assert "from x(0) = (0.5, -0.5) the run stops at t = 11.7" in check.message
    assert check.worst < check.tol == 100 and check_sampled(b.derivation).status == "ok"
    corner = check_closed_loop(Build(_sampled({"actuator": {"u_max": 3}, "simulation.t_end": 100})))
    assert corner.status == "FAIL" and "from the corner x(0) = (-1.5, -1.5) the run stops at t = 1.71" in corner.message


def test_closed_loop_run_warns_where_a_run_leaves_the_region_and_is_ok_inside():
    from fogen.checks.closed_loop import check_closed_loop
    from fogen.codegen.pipeline import Build

    # the spec's run leaves the box (x2 below -1 at t = 0.1) and comes back; the corners' runs come back
    left = check_closed_loop(Build(_sampled({"region.x": [[-1.2, 1.2], [-1, 1]]})))
    assert left.status == "WARN" and left.passed and "corners" not in left.message.split(": ", 1)[1]
    assert "from x(0): the run leaves the operating region at t = 0.1 (x2 = -1.003 outside [-1, 1]" in left.message
    # the preset's guard freezes the estimates outside the box: from 2 corners the loop stays out
    stranded = check_closed_loop(Build(_sampled({})))
    assert stranded.status == "WARN" and "from 2 of 4 corners the run does not return to the region" in stranded.message
    assert "the region guard froze the estimates there (OUT_OF_REGION at 3982 samples from t = 0.01)" in stranded.message
    inside = check_closed_loop(Build(_sampled({"region.guard": False})))
    assert inside.status == "ok" and "every run inside the region to t = 40" in inside.message


def test_closed_loop_run_skips_without_a_simulation():
    import fogen
    from fogen.checks.closed_loop import check_closed_loop

    spec = chain_spec(2)
    assert spec.simulation is None
    check = check_closed_loop(fogen.build(spec))
    assert check.status == "skip" and check.passed and "no simulation section" in check.message


def test_corner_states_are_every_corner_up_to_n_4_then_a_fixed_draw():
    from fogen.checks.closed_loop import CORNERS, corner_states

    assert corner_states(((-1, 1), (-2, 2))) == [(-1, -2), (-1, 2), (1, -2), (1, 2)]
    box = tuple((-float(i), float(i)) for i in range(1, 8))
    many = corner_states(box)
    assert len(many) == len(set(many)) == CORNERS and many == corner_states(box)
    assert all(abs(v) == i for c in many for i, v in enumerate(c, start=1))


def test_leaves_region_names_the_first_sample_outside():
    from types import SimpleNamespace

    import numpy as np

    from fogen.checks.closed_loop import leaves_region

    cols = {"x1": np.array([0.0, 0.5, 2.5, 0.1]), "x2": np.array([0.0, -1.0, 0.0, -3.0]),
            "r": np.array([0.0, 0.0, 0.0, 0.0])}
    res = SimpleNamespace(t=np.array([0.0, 0.1, 0.2, 0.3]), column=cols.__getitem__)
    region = SimpleNamespace(x=((-1.0, 2.0), (-2.0, 2.0)), r=(-1.0, 1.0))
    assert leaves_region(res, region).startswith("the run leaves the operating region at t = 0.2 "
                                                 "(x1 = 2.5 outside [-1, 2]; 2 of 4 samples outside)")
    cols["x1"][2], cols["x2"][3], cols["r"][1] = 0.0, 0.0, 1.5
    assert "at t = 0.1 (r = 1.5 outside [-1, 1]; 1 of 4" in leaves_region(res, region)
    cols["r"][1] = 0.0
    assert leaves_region(res, region) is None


def test_robust_variants_differ_only_in_the_robust_term_in_c(controller_of):
    """At the same state and time, the emitted u and D_hat law of the three
    variants differ exactly by the robust term s(z_n) (sg / sign / atan(10 z))."""
    import numpy as np

    from fogen.codegen.binding import open_library

    spec = lambda robust: make_spec([[x[0] ** 2], [x[0] * x[1]]], eta=2, robust=robust, name=f"v_{robust}")
    built = {}
    for robust in ("sg", "sign", "atan10"):
        ctrl = controller_of(spec(robust))
        code = emit(ctrl)
        assert verify(ctrl, code, points=100).passed
        built[robust] = open_library(code)
    rng = np.random.default_rng(4)
    for _ in range(50):
        t, xs, r, dr = rng.uniform(0, 3), rng.uniform(-1, 1, 2), rng.uniform(-1, 1), rng.uniform(-1, 1)
        est = rng.uniform(-1, 1, 5)
        out = {k: cf.evaluate("control_law", t, xs, r, dr, est) for k, cf in built.items()}
        z = built["sg"].evaluate("errors", xs, r, dr, est)[0][1]          # z_2 (the same in every variant)
        D_hat, eps = est[-1], np.exp(-t)
        s = {"sg": z / np.hypot(z, eps), "sign": np.sign(z), "atan10": np.arctan(10 * z)}
        for k in ("sign", "atan10"):
            np.testing.assert_allclose(out[k][0] - out["sg"][0], (s["sg"] - s[k]) * D_hat, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(out[k][1][-1], 2 * z * s[k], rtol=1e-12, atol=1e-14)
            np.testing.assert_array_equal(out[k][1][:-1], out["sg"][1][:-1])


def test_closed_loop_run_that_cannot_run_is_a_warn(monkeypatch):
    """A run the simulator refuses is not checked, and the check says so (a WARN, never an ok)."""
    import fogen.simulation.simulate as simulation
    from fogen.checks.closed_loop import check_closed_loop
    from fogen.codegen.pipeline import Build
    from fogen.core.errors import FogenError
    from fogen.frontend.spec import load_spec

    b = Build(load_spec(str(EXAMPLES / "first_order.yaml")))

    def refuse(*args, **kwargs):
        raise FogenError("first_order: too many plant steps")

    monkeypatch.setattr(simulation, "simulate", refuse)
    check = check_closed_loop(b)
    assert check.status == "WARN" and check.passed and "not run (first_order: too many plant steps)" in check.message

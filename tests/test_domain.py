"""The operating region and the real domains of spec expressions (issue 17 item 2).

The reader proves, by interval bisection over `region.x`, that every non-integer or variable
power has a positive base, every log a positive argument, every denominator (and tan's cosine)
no zero; it rejects a spec where it finds a point that breaks one, with the point. verify draws
its points inside the region, so on a spec the reader accepted it never meets a complex value:
the property test feeds random whitelisted expressions (restricted domains included) through
the reader and runs verify on every spec it accepts.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from support.helpers import EXAMPLES, ROOT
from fogen.checks.verify import verify
from fogen.codegen.emit import emit
from fogen.core.errors import FogenError, InternalError, SpecError
from fogen.core.symbols import states
from fogen.design.derive import derive
from fogen.design.model import build_model
from fogen.frontend.domain import first_domain_problem
from fogen.frontend.spec import parse_spec

BASE = (EXAMPLES / "paper_second_order.yaml").read_text()
PHI1 = '"-0.4*x1**2"'
X1, X2, X3 = states(3)


def spec_text(phi1: str, region: str | None = None) -> str:
    """Example 1 with phi_1 replaced; with a region, r(t) is set to the middle of x1's box (the
    region must hold the target x1 = r)."""
    text = BASE.replace(PHI1, f'"{phi1}"')
    if region is not None:
        text = text.replace("\ndesign:\n", f"\nregion:\n  x: {region}\ndesign:\n", 1)
        lo, hi = (float(v) for v in region.strip("[]").split("]")[0].split(","))
        text = text.replace('  r: "0" ', f'  r: "{(lo + hi) / 2:g}" ', 1)
    return text


ISSUE_CASES = ["x1**x1", "x1**(x1**2)", "x1**sin(x1)", "sin(x1)**(x1**2)", "log(x1)"]


@pytest.mark.parametrize("phi", ISSUE_CASES)
def test_restricted_domains_outside_the_region_are_located_errors(phi):
    with pytest.raises(SpecError) as err:
        parse_spec(spec_text(phi), "plant.yaml")
    message = str(err.value)
    assert message.startswith("plant.yaml:7: phi[0][0]:") and "must be > 0 over the region" in message
    assert "x1 = 0" in message and "region.x" in message and "\n" not in message


@pytest.mark.parametrize("phi", ISSUE_CASES)
def test_restricted_domains_inside_a_positive_region_verify(phi):
    spec = parse_spec(spec_text(phi, "[[0.1, 2], [-2, 2]]"), "plant.yaml")
    ctrl = derive(build_model(spec))
    report = verify(ctrl, emit(ctrl), points=20)
    assert all(c.passed for c in report.checks[:3]), [c.line() for c in report.checks]


def test_verify_draws_inside_the_region():
    from fogen.checks.verify import _Sampler

    spec = parse_spec(spec_text("x1**x1", "[[0.1, 2], [-3, -1]]"), "plant.yaml")
    ctrl = derive(build_model(spec))
    sampler = _Sampler(ctrl, seed=3)
    points = [sampler.point() for _ in range(500)]
    m = ctrl.model
    assert all(0.1 <= p[m.x[0]] <= 2 and -3 <= p[m.x[1]] <= -1 for p in points)
    assert all(0.1 <= p[m.r] <= 1 for p in points)              # default r range clipped into x1's box
    assert spec.simulation.r == sp.Rational(21, 20)


@pytest.mark.parametrize("expr, box, expected", [
    (1 / (X1 - sp.Rational(3, 10)), {X1: (-1.5, 1.5)}, ("!= 0", 0.3)),
    (sp.tan(2 * X1), {X1: (-1.5, 1.5)}, ("!= 0", -0.785398)),
    (sp.log(X1 ** 2 + X2 ** 2 - 1), {X1: (-1.5, 1.5), X2: (-1.5, 1.5)}, ("> 0", None)),
    (sp.sqrt(X1 + 2) + sp.log(X1 + 3), {X1: (-1.5, 1.5)}, None),
    (1 / (X1 ** 2 - 2 * X1 + 2), {X1: (-5.0, 5.0)}, None),      # interval overestimation removed by bisection
    (X1 ** X2, {X1: (0.5, 2.0), X2: (-3.0, 3.0)}, None),
    (sp.log(sp.log(X1)), {X1: (1.5, 3.0)}, None),
    (sp.log(sp.log(X1)), {X1: (0.5, 3.0)}, ("> 0", None)),
])
def test_domain_conditions(expr, box, expected):
    problem = first_domain_problem(expr, box)
    if expected is None:
        assert problem is None
        return
    condition, zero = expected
    assert problem is not None and problem.condition == condition and problem.witness is not None
    for symbol, value in problem.witness.items():
        assert box[symbol][0] <= value <= box[symbol][1]
    if zero is not None:
        assert abs(next(iter(problem.witness.values())) - zero) < 1e-6


def test_an_undecidable_condition_is_an_error_not_a_pass():
    problem = first_domain_problem(1 / (X1 ** 2 - 2 * X1 + 1), {X1: (-1.5, 1.5)})  # (x1 - 1)^2: no sign change
    assert problem is not None and problem.witness is None and "could not be shown" in problem.describe()


@pytest.mark.parametrize("region, message", [
    ("[[1, 0], [-1, 1]]", "needs lo < hi"),
    ("[[0, 1]]", "expected 2 values"),
    ("[[0, 1], [-1, inf]]", "finite number"),
])
def test_bad_regions_are_located_errors(region, message):
    with pytest.raises(SpecError) as err:
        parse_spec(spec_text("-0.4*x1**2", region), "plant.yaml")
    assert message in str(err.value) and "region.x" in str(err.value)


def test_x0_outside_the_region_is_a_warning():
    spec = parse_spec(spec_text("-0.4*x1**2", "[[0.6, 2], [-2, 2]]"), "plant.yaml")
    assert any("simulation.x0" in w and "outside the operating region" in w for w in spec.warnings)


def test_cli_rejects_with_exit_2_and_one_line(tmp_path):
    path = tmp_path / "plant.yaml"
    path.write_text(spec_text("log(x1)"))
    res = subprocess.run([sys.executable, "-m", "fogen", "verify", str(path)], capture_output=True, text=True,
                         cwd=tmp_path, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}, timeout=300)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not list(tmp_path.glob("generated"))


# -- property: verify never raises on a spec the reader accepted -------------------------

_LEAVES = st.sampled_from(["x1", "x1", "2", "0.5", "3"])
_FUNCS = st.sampled_from(["sin", "cos", "exp", "log", "sqrt", "tanh", "atan", "tan", "sinh", "cosh"])


def _grow(children):
    return st.one_of(
        st.tuples(st.sampled_from(["+", "-", "*", "/", "**"]), children, children).map(
            lambda t: f"({t[1]}){t[0]}({t[2]})"),
        st.tuples(_FUNCS, children).map(lambda t: f"{t[0]}({t[1]})"),
    )


EXPRESSIONS = st.recursive(_LEAVES, _grow, max_leaves=5)
REGIONS = st.sampled_from(["[[-1.5, 1.5], [-1.5, 1.5]]", "[[0.2, 2], [-2, 2]]", "[[1.2, 3], [-1, 1]]"])


@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(phi=EXPRESSIONS, region=REGIONS)
def test_verify_never_raises_on_an_accepted_spec(phi, region):
    try:
        spec = parse_spec(spec_text(phi, region), "plant.yaml")
    except SpecError:
        return                                    # rejected with a located line: fine
    try:
        ctrl = derive(build_model(spec))
        verify(ctrl, emit(ctrl), points=4)
    except InternalError as exc:                  # pragma: no cover - the failure this test exists for
        pytest.fail(f"internal error on accepted spec phi_1 = {phi!r}, region {region}: {exc}")
    except FogenError:
        pass                                      # a reported failure (e.g. g too small) is allowed

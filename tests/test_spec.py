"""Stage 1: YAML spec -> PlantSpec. Every error names file, key and YAML line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import sympy as sp
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from fogen.core.errors import SpecError
from fogen.frontend import expr as expr_module
from fogen.frontend.expr import FUNCTIONS
from fogen.frontend.spec import ROBUST_TERMS, PlantSpec, load_spec, parse_spec
from fogen.core.symbols import TIME, state, unit_step

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
X1, X2, X3 = state(1), state(2), state(3)
R = sp.Rational
FILE = "plant.yaml"
MARK = "#<"   # ends the line an error must point at

BASE = """\
name: demo
alpha: 0.95
phi:
  - ["-0.4*x1**2"]
  - ["-0.1*x2 + (x2 - 0.5*x1**2)/(1 + x1**4)"]
g: "1"
design:
  c: [30, 1]
  Gamma: [2, 2]
  lambda: [2]
  eta: 4
  a: 1
simulation:
  theta: [[1], [1]]
  d: "sin(t) + cos(t) + 2*U(t - 15)"
  r: "sin(0.5*t)"
  x0: [0.5, -0.5]
  t_end: 40
  h: 0.01
  initial_estimates:
    theta_v: [[0], [0, 0]]
    rho: [0]
    D: 0
"""


def edit(old: str, new: str, text: str = BASE) -> str:
    """BASE with one exact line fragment replaced (it must occur exactly once)."""
    assert text.count(old) == 1, old
    return text.replace(old, new)


def marked_line(text: str) -> int:
    (line,) = [k for k, row in enumerate(text.splitlines(), start=1) if row.rstrip().endswith(MARK)]
    return line


def error(text: str, key: str, *fragments: str, line: int | None = None) -> SpecError:
    """Parse `text`, expect a SpecError at `key` on the marked line (or `line`)."""
    with pytest.raises(SpecError) as info:
        parse_spec(text, FILE)
    err = info.value
    expected_line = marked_line(text) if line is None else line
    assert (err.file, err.key, err.line) == (FILE, key, expected_line), str(err)
    message = str(err)
    assert message.startswith(f"{FILE}:{expected_line}: {key}: " if key else f"{FILE}:{expected_line}: ")
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message
    return err


def parse(text: str = BASE) -> PlantSpec:
    return parse_spec(text, FILE)


# --- the examples --------------------------------------------------------------------------

def test_paper_second_order_example() -> None:
    spec = load_spec(str(EXAMPLES / "paper_second_order.yaml"))
    assert spec.name == "paper_second_order"
    assert spec.alpha == R(95, 100) and isinstance(spec.alpha, sp.Rational)
    assert spec.phi == ((-R(2, 5) * X1**2,), (-R(1, 10) * X2 + (X2 - R(1, 2) * X1**2) / (1 + X1**4),))
    assert spec.g == 1
    assert (spec.n, spec.p, spec.q) == (2, (1, 1), (1, 2))
    design = spec.design
    assert design.c == (30, 1) and design.lam == (2,) and design.eta == 4 and design.a == 1
    assert design.Gamma == (sp.ImmutableMatrix([[2]]), sp.ImmutableMatrix([[2, 0], [0, 2]]))
    sim = spec.simulation
    assert sim.theta == ((1,), (1,))
    assert sim.d == sp.sin(TIME) + sp.cos(TIME) + 2 * unit_step(TIME - 15)
    assert sim.r == 0
    assert sim.x0 == (R(1, 2), -R(1, 2))
    assert (sim.t_end, sim.h) == (40, R(1, 100))
    assert sim.initial_estimates.theta_v == ((0,), (0, 0))
    assert spec.warnings == ()
    assert spec.source == str(EXAMPLES / "paper_second_order.yaml")


def test_paper_tracking_example_differs_only_in_reference() -> None:
    stab = load_spec(EXAMPLES / "paper_second_order.yaml")
    track = load_spec(EXAMPLES / "paper_second_order_tracking.yaml")
    assert track.simulation.r == sp.sin(TIME / 2)
    assert (track.phi, track.g, track.design, track.alpha) == (stab.phi, stab.g, stab.design, stab.alpha)
    assert track.simulation.d == stab.simulation.d and track.simulation.x0 == stab.simulation.x0


def test_chua_hartley_example() -> None:
    spec = load_spec(EXAMPLES / "chua_hartley.yaml")
    assert spec.alpha == R(98, 100)
    assert spec.phi == ((R(10, 7) * (X1 - X1**3),), (10 * X1 - X2,), (-R(100, 7) * X2,))
    assert (spec.n, spec.p, spec.q) == (3, (1, 1, 1), (1, 2, 3))
    assert spec.design.c == (2, 2, 2) and spec.design.lam == (1, 1) and spec.design.eta == R(1, 10)
    assert spec.design.Gamma == tuple(sp.ImmutableMatrix(sp.eye(k) * R(1, 10)) for k in (1, 2, 3))
    sim = spec.simulation
    assert sim.d == sp.sin(2 * TIME) / 2 + 3 * unit_step(TIME - 10)
    assert sim.x0 == (R(4, 5), -2, 1) and sim.theta == ((1,), (1,), (1,))
    assert sim.initial_estimates.theta_v == ((0,), (0, 0), (0, 0, 0))
    assert sim.initial_estimates.rho == (0, 0) and sim.initial_estimates.D == 0


@pytest.mark.parametrize("name", ["paper_second_order", "paper_second_order_tracking", "chua_hartley"])
def test_example_values_the_paper_leaves_open_are_commented(name: str) -> None:
    text = (EXAMPLES / f"{name}.yaml").read_text()
    for key in ("a:", "t_end:", "h:"):
        (row,) = [row for row in text.splitlines() if row.strip().startswith(key)]
        assert "not given by the paper; our choice because" in row
    assert "initial_estimates" in text and text.count("not given by the paper") >= 4


def test_all_numbers_are_exact() -> None:
    spec = parse()
    numbers = [spec.alpha, *spec.design.c, *spec.design.lam, spec.design.eta, spec.design.a,
               *spec.simulation.x0, spec.simulation.h, spec.simulation.t_end]
    assert all(isinstance(v, sp.Rational) for v in numbers)
    exprs = [*spec.phi[0], *spec.phi[1], spec.g, spec.simulation.d, spec.simulation.r]
    assert not any(e.atoms(sp.Float) for e in exprs)
    assert spec.simulation.h == R(1, 100)


# --- properties and defaults ---------------------------------------------------------------

def test_p_and_q_for_vector_regressors() -> None:
    text = """\
name: vec
alpha: 1
phi:
  - ["x1", "x1**2"]
  - ["x2"]
  - ["x3", "sin(x1)", "x2*x3"]
g: "2 + cos(x1)"
design: {c: [1, 1, 1], Gamma: [1, 1, 1], lambda: [1, 1], eta: 1, a: 1}
"""
    spec = parse(text)
    assert (spec.n, spec.p, spec.q) == (3, (2, 1, 3), (2, 3, 6))
    assert spec.phi[2] == (X3, sp.sin(X1), X2 * X3)
    assert [m.shape for m in spec.design.Gamma] == [(2, 2), (3, 3), (6, 6)]
    assert spec.alpha == 1 and spec.warnings == ()


def test_gamma_forms() -> None:
    text = edit('  - ["-0.4*x1**2"]', '  - ["x1", "x1**3"]', BASE.split("simulation:")[0])
    scalar = parse(edit("Gamma: [2, 2]", "Gamma: [3, 0.5]", text)).design.Gamma
    assert scalar == (3 * sp.eye(2), R(1, 2) * sp.eye(3))
    diagonal = parse(edit("Gamma: [2, 2]", "Gamma: [[1, 2], [1, 2, 3]]", text)).design.Gamma
    assert diagonal == (sp.diag(1, 2), sp.diag(1, 2, 3))
    matrix = parse(edit("Gamma: [2, 2]", "Gamma: [[[2, 1], [1, 2]], [[4, 1, 0], [1, 3, 0.5], [0, 0.5, 2]]]",
                        text)).design.Gamma
    assert matrix[0] == sp.Matrix([[2, 1], [1, 2]])
    assert matrix[1] == sp.Matrix([[4, 1, 0], [1, 3, R(1, 2)], [0, R(1, 2), 2]])
    assert all(isinstance(m, sp.ImmutableMatrix) for m in scalar + diagonal + matrix)


def test_defaults() -> None:
    text = BASE.split("simulation:")[0]
    spec = parse(text)
    assert spec.simulation is None
    assert spec.precision == "double"
    assert spec.design.eps_min == 0 and spec.design.robust == "sg"
    sim = parse(edit("  initial_estimates:\n    theta_v: [[0], [0, 0]]\n    rho: [0]\n    D: 0\n", "")).simulation
    assert sim.initial_estimates.theta_v == ((0,), (0, 0))
    assert sim.initial_estimates.rho == (0,) and sim.initial_estimates.D == 0
    no_signals = parse(edit('  d: "sin(t) + cos(t) + 2*U(t - 15)"\n  r: "sin(0.5*t)"\n', "")).simulation
    assert no_signals.d == 0 and no_signals.r == 0


def test_optional_settings() -> None:
    text = edit("  a: 1\n", "  a: 1\n  eps_min: 1e-3\n  robust: atan10\n")
    spec = parse(edit("g: \"1\"\n", "g: \"1\"\nprecision: float\n", text))
    assert spec.precision == "float"
    assert spec.design.eps_min == R(1, 1000) and spec.design.robust == "atan10"
    init = edit("    theta_v: [[0], [0, 0]]", "    theta_v: [[1.5], [-1, 10/7]]")
    assert parse(init).simulation.initial_estimates.theta_v == ((R(3, 2),), (-1, R(10, 7)))


def test_first_order_plant_needs_no_lambda() -> None:
    text = """\
name: first
alpha: 0.5
phi: [["x1"]]
g: 1
design: {c: [1], Gamma: [1], eta: 1, a: 2}
simulation: {theta: [[2]], x0: [1], t_end: 1, h: 0.1, initial_estimates: {rho: []}}
"""
    spec = parse(text)
    assert spec.n == 1 and spec.design.lam == () and spec.simulation.initial_estimates.rho == ()
    assert parse(edit("eta: 1", "lambda: [], eta: 1", text)).design.lam == ()


def test_expression_fields_may_be_yaml_numbers() -> None:
    spec = parse(edit('g: "1"', "g: 2.5"))
    assert spec.g == R(5, 2)
    assert parse(edit('  r: "sin(0.5*t)"', "  r: 0")).simulation.r == 0


def test_lines_are_recorded_for_keys_and_elements() -> None:
    lines = parse().lines
    assert lines["g"] == 6
    assert lines["phi[1]"] == 5 and lines["phi[1][0]"] == 5
    assert lines["design.Gamma"] == 9 and lines["design.Gamma[1]"] == 9
    assert lines["simulation.initial_estimates.theta_v[1][0]"] == 21
    assert lines["simulation.h"] == 19


# --- hash ------------------------------------------------------------------------------------

def test_hash_ignores_comments_whitespace_and_key_order() -> None:
    reference = parse().spec_hash
    assert len(reference) == 64
    commented = "# a comment\n" + edit("alpha: 0.95", "alpha:    0.95   # the order")
    reordered = edit("name: demo\nalpha: 0.95\n", "alpha: 0.95\nname: demo\n")
    flow = edit("  c: [30, 1]", "  c:\n    - 30\n    - 1")
    assert parse(commented).spec_hash == parse(reordered).spec_hash == parse(flow).spec_hash == reference


def test_hash_changes_with_any_value() -> None:
    reference = parse().spec_hash
    for old, new in [("alpha: 0.95", "alpha: 0.9"), ("c: [30, 1]", "c: [30, 2]"), ('g: "1"', 'g: "2"'),
                     ("h: 0.01", "h: 0.02"), ("alpha: 0.95", "alpha: 0.950")]:
        assert parse(edit(old, new)).spec_hash != reference, new


def test_hash_is_sha256_of_canonical_json() -> None:
    import hashlib

    text = "name: n\nalpha: 1\nphi: [[x1]]\ng: 1\ndesign: {c: [1], Gamma: [1], eta: 1, a: 1}\n"
    data = {"name": "n", "alpha": "1", "phi": [["x1"]], "g": "1",
            "design": {"c": ["1"], "Gamma": ["1"], "eta": "1", "a": "1"}}
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"))
    assert parse(text).spec_hash == hashlib.sha256(canonical.encode()).hexdigest()


# --- errors: YAML and structure --------------------------------------------------------------

def test_yaml_syntax_error() -> None:
    error(edit("  a: 1", "  a: 1\n   b: 2  " + MARK), "", "YAML syntax error")


def test_yaml_tab_error() -> None:
    error(edit("  eta: 4", "\teta: 4  " + MARK), "", "YAML syntax error")


@pytest.mark.parametrize("text", ["- a\n- b\n", "just text\n", "42\n"])
def test_top_level_must_be_a_mapping(text: str) -> None:
    error(text, "", "expected a mapping", line=1)


def test_empty_spec() -> None:
    error("# only a comment\n", "", "spec is empty", line=1)


@pytest.mark.parametrize(
    "old, key, line",
    [("name: demo\n", "name", 1), ("alpha: 0.95\n", "alpha", 1), ('g: "1"\n', "g", 1),
     ("  c: [30, 1]\n", "design.c", 7), ("  Gamma: [2, 2]\n", "design.Gamma", 7),
     ("  eta: 4\n", "design.eta", 7), ("  a: 1\n", "design.a", 7),
     ("  lambda: [2]\n", "design.lambda", 7), ("  h: 0.01\n", "simulation.h", 13),
     ("  theta: [[1], [1]]\n", "simulation.theta", 13)],
)
def test_missing_required_key(old: str, key: str, line: int) -> None:
    error(edit(old, ""), key, "required key is missing", line=line)


def test_missing_phi_and_design() -> None:
    error(BASE.split("phi:")[0] + 'g: "1"\n', "phi", "required key is missing", line=1)
    error(BASE.split("design:")[0], "design", "required key is missing", line=1)


@pytest.mark.parametrize(
    "old, new, key, hint",
    [("name: demo", "nmae: demo  " + MARK, "nmae", "did you mean 'name'?"),
     ("  Gamma: [2, 2]", "  Gama: [2, 2]  " + MARK, "design.Gama", "did you mean 'Gamma'?"),
     ("  h: 0.01", "  h: 0.01\n  hh: 1  " + MARK, "simulation.hh", "did you mean 'h'?"),
     ("    D: 0", "    D: 0\n    rho_hat: [0]  " + MARK, "simulation.initial_estimates.rho_hat", "allowed here"),
     ("  a: 1", "  a: 1\n  zzz: 1  " + MARK, "design.zzz", "allowed here: c, Gamma")],
)
def test_unknown_key(old: str, new: str, key: str, hint: str) -> None:
    error(edit(old, new), key, "unknown key", hint)


def test_duplicate_keys() -> None:
    error(edit("  eta: 4", "  eta: 4\n  eta: 5  " + MARK), "design.eta", "duplicate key 'eta'", "line 11")
    error(edit('g: "1"', 'g: "1"\ng: "2"  ' + MARK), "g", "duplicate key")


def test_yaml_aliases_are_rejected() -> None:
    error(edit("  c: [30, 1]", "  c: &gains [30, 1]\n  Gamma: *gains  " + MARK).replace("  Gamma: [2, 2]\n", ""),
          "design.Gamma", "aliases")


def test_section_must_be_a_mapping() -> None:
    error(edit("design:\n  c: [30, 1]", "design: [1, 2]  " + MARK + "\nfoo:\n  c: [30, 1]").split("foo:")[0],
          "design", "expected a mapping")


# --- errors: values ----------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["0", "1.5", "-0.2", "1.0000001"])
def test_alpha_out_of_range(value: str) -> None:
    error(edit("alpha: 0.95", f"alpha: {value}  " + MARK), "alpha", "0 < alpha <= 1")


@pytest.mark.parametrize(
    "value, fragment",
    [("true", "boolean"), ("yes", "boolean"), ("~", "null"), (".inf", "finite"), (".nan", "finite"),
     ("'four'", "expected a number"), ("[1]", "a list"), ("{x: 1}", "a mapping"), ("x1", "expected a number")],
)
def test_numeric_fields_reject_non_numbers(value: str, fragment: str) -> None:
    error(edit("  eta: 4", f"  eta: {value}  " + MARK), "design.eta", fragment)


def test_phi_empty() -> None:
    error(edit('phi:\n  - ["-0.4*x1**2"]\n  - ["-0.1*x2 + (x2 - 0.5*x1**2)/(1 + x1**4)"]', "phi: []  " + MARK),
          "phi", "is empty")


def test_phi_i_empty() -> None:
    error(edit('  - ["-0.4*x1**2"]', "  - []  " + MARK), "phi[0]", "phi_1 is empty")


def test_phi_i_must_be_a_list() -> None:
    error(edit('  - ["-0.4*x1**2"]', '  - "-0.4*x1**2"  ' + MARK), "phi[0]", "expected a list", '["..."]')


def test_strict_feedback_violation() -> None:
    error(edit('  - ["-0.4*x1**2"]', '  - ["-0.4*x2**2"]  ' + MARK), "phi[0][0]",
          "x2 violates strict feedback", "phi_1 may use x1 only")


def test_name_that_is_not_a_state() -> None:
    error(edit('  - ["-0.1*x2 + (x2 - 0.5*x1**2)/(1 + x1**4)"]', '  - ["x1", "x3"]  ' + MARK), "phi[1][1]",
          "'x3' is not a state", "n = 2")


@pytest.mark.parametrize("field_old, field_new, key", [
    ('  - ["-0.4*x1**2"]', '  - ["t*x1"]  ', "phi[0][0]"),
    ('g: "1"', 'g: "1 + t"  ', "g"),
])
def test_time_in_phi_or_g(field_old: str, field_new: str, key: str) -> None:
    error(edit(field_old, field_new + MARK), key, "t is not allowed", "only in d and r")


@pytest.mark.parametrize("text, fragment", [
    ("foo*x1", "unknown name 'foo': phi_1 may use x1"),
    ("erf(x1)", "unknown function 'erf'"),
    ("x1^2", "use ** for powers"),
    ("__import__('os').system('true')", "attribute access"),
    ("x1**99999999", "too large"),
])
def test_bad_phi_expression(text: str, fragment: str) -> None:
    error(edit('  - ["-0.4*x1**2"]', f'  - ["{text}"]  ' + MARK), "phi[0][0]", fragment)


@pytest.mark.parametrize("function", ["U", "abs", "Abs", "sign", "Heaviside", "Max", "Min"])
def test_non_smooth_functions_in_phi_and_g(function: str) -> None:
    error(edit('  - ["-0.4*x1**2"]', f'  - ["{function}(x1)"]  ' + MARK), "phi[0][0]", "not smooth")
    error(edit('g: "1"', f'g: "2 + {function}(x1)"  ' + MARK), "g", "not smooth")


def test_signals_may_not_use_states() -> None:
    error(edit('  d: "sin(t) + cos(t) + 2*U(t - 15)"', '  d: "x1 + U(t)"  ' + MARK), "simulation.d",
          "d cannot depend on the state", "it may use t only")


@pytest.mark.parametrize("value", ["{a: 1}", "[x1]", "true", "null"])
def test_expression_field_type(value: str) -> None:
    error(edit('g: "1"', f"g: {value}  " + MARK), "g", "expected an expression")


@pytest.mark.parametrize("old, new, key, fragment", [
    ("  c: [30, 1]", "  c: [30, 1, 2]", "design.c", "expected 2 values"),
    ("  Gamma: [2, 2]", "  Gamma: [2]", "design.Gamma", "expected 2 values"),
    ("  lambda: [2]", "  lambda: [2, 3]", "design.lambda", "expected 1 value (lambda_1)"),
    ("  theta: [[1], [1]]", "  theta: [[1]]", "simulation.theta", "expected 2 values"),
    ("  theta: [[1], [1]]", "  theta: [[1], [1, 2]]", "simulation.theta[1]", "p_2 = 1"),
    ("  x0: [0.5, -0.5]", "  x0: [0.5]", "simulation.x0", "expected 2 values"),
    ("    theta_v: [[0], [0, 0]]", "    theta_v: [[0], [0]]",
     "simulation.initial_estimates.theta_v[1]", "q_2 = 2"),
    ("    theta_v: [[0], [0, 0]]", "    theta_v: [[0]]", "simulation.initial_estimates.theta_v", "expected 2"),
    ("    rho: [0]", "    rho: [0, 1]", "simulation.initial_estimates.rho", "expected 1 value"),
    ("    D: 0", "    D: [0]", "simulation.initial_estimates.D", "expected a number"),
    ("  c: [30, 1]", "  c: 30", "design.c", "expected a list"),
])
def test_wrong_lengths(old: str, new: str, key: str, fragment: str) -> None:
    error(edit(old, f"{new}  " + MARK), key, fragment)


def test_lambda_given_for_first_order_plant() -> None:
    text = "name: first\nalpha: 1\nphi: [[x1]]\ng: 1\ndesign:\n  c: [1]\n  Gamma: [1]\n  lambda: [1]  #<\n" \
           "  eta: 1\n  a: 1\n"
    error(text, "design.lambda", "expected 0 values")


@pytest.mark.parametrize("gamma, key, fragment", [
    ("[2, [[1, 2], [3, 1]]]", "design.Gamma[1][0][1]", "must be symmetric"),
    ("[2, [[1, 2], [2, 1]]]", "design.Gamma[1]", "not positive definite"),
    ("[2, [[0, 0], [0, 1]]]", "design.Gamma[1]", "not positive definite"),
    ("[2, [[1, 0, 0], [0, 1, 0], [0, 0, 1]]]", "design.Gamma[1]", "expected 2 values"),
    ("[2, [[1, 0], [0, 1, 0]]]", "design.Gamma[1][1]", "expected 2 values"),
    ("[2, [1, [0, 1]]]", "design.Gamma[1]", "mixes numbers and rows"),
    ("[2, [1, -1]]", "design.Gamma[1][1]", "must be > 0"),
    ("[0, 2]", "design.Gamma[0]", "must be > 0"),
])
def test_gamma_not_spd_or_wrong_size(gamma: str, key: str, fragment: str) -> None:
    error(edit("  Gamma: [2, 2]", f"  Gamma: {gamma}  " + MARK), key, fragment)


@pytest.mark.parametrize("old, new, key, label", [
    ("  c: [30, 1]", "  c: [30, 0]", "design.c[1]", "c_2 must be > 0, got 0"),
    ("  c: [30, 1]", "  c: [-30, 1]", "design.c[0]", "c_1 must be > 0, got -30"),
    ("  lambda: [2]", "  lambda: [0]", "design.lambda[0]", "lambda_1"),
    ("  eta: 4", "  eta: -4", "design.eta", "eta"),
    ("  a: 1", "  a: 0", "design.a", "a (epsilon"),
    ("  t_end: 40", "  t_end: 0", "simulation.t_end", "t_end"),
    ("  h: 0.01", "  h: -0.01", "simulation.h", "got -0.01"),
])
def test_non_positive_values(old: str, new: str, key: str, label: str) -> None:
    err = error(edit(old, f"{new}  " + MARK), key, "must be > 0")
    assert label in str(err)


def test_negative_eps_min() -> None:
    error(edit("  a: 1", "  a: 1\n  eps_min: -1e-3  " + MARK), "design.eps_min", ">= 0")


def test_step_larger_than_horizon() -> None:
    error(edit("  h: 0.01", "  h: 41  " + MARK), "simulation.h", "larger than t_end")


@pytest.mark.parametrize("g", ["0", "x1 - x1", "sin(x1)**2 + cos(x1)**2 - 1", "0*x2"])
def test_g_identically_zero(g: str) -> None:
    error(edit('g: "1"', f'g: "{g}"  ' + MARK), "g", "identically zero")


@pytest.mark.parametrize("g, fragment", [
    ("x1", "g = 0 at x1 = 0, x2 = 0"),
    ("1 + x1*x2", "changes sign"),
    ("(x1 - 2)**2", "g = 0 near x1 = 2"),
    ("4*x1**2 - 12*x1 + 9", "g = 0 near x1 = 1.5"),
])
def test_g_that_can_vanish_is_a_warning(g: str, fragment: str) -> None:
    spec = parse(edit('g: "1"', f'g: "{g}"'))
    (warning,) = spec.warnings
    assert warning.startswith(f"{FILE}:6: g: ")
    assert fragment in warning


def test_g_not_real_on_the_region_is_an_error() -> None:
    """sqrt(-1 - x1**2) is real nowhere: the domain check over region.x rejects it (it used to be a
    warning that g 'cannot be evaluated')."""
    error(edit('g: "1"', 'g: "sqrt(-1 - x1**2)"  ' + MARK), "g", "must be > 0 over the region")


@pytest.mark.parametrize("g", ["1", "-3", "2 + sin(x1)", "x1**2 - 2*sqrt(3)*x1 + 4", "1 + x1**2 + x2**4",
                               "exp(x1)", "1/(1 + x2**2)"])
def test_g_bounded_away_from_zero_has_no_warning(g: str) -> None:
    assert parse(edit('g: "1"', f'g: "{g}"')).warnings == ()


@pytest.mark.parametrize("old, new, key", [
    ("g: \"1\"", "g: \"1\"\nprecision: quad", "precision"),
    ("  a: 1", "  a: 1\n  robust: tanh", "design.robust"),
    ("  a: 1", "  a: 1\n  robust: true", "design.robust"),
])
def test_choices(old: str, new: str, key: str) -> None:
    error(edit(old, f"{new}  " + MARK), key, "one of")


def test_choice_sets_are_the_public_tuples() -> None:
    for robust in ROBUST_TERMS:
        assert parse(edit("  a: 1", f"  a: 1\n  robust: {robust}")).design.robust == robust


@pytest.mark.parametrize("name, fragment", [
    ("1abc", "not a C identifier"), ("my-plant", "not a C identifier"), ("int", "C keyword"),
    ("while", "C keyword"), ("__x", "reserved"), ("_Plant", "reserved"), ("_a", "reserved"), ("_", "reserved"),
    ("a" * 41, "too long"),
    ("123", "not a C identifier"), ("'x y'", "not a C identifier"), ("null", "expected a C identifier"),
])
def test_invalid_name(name: str, fragment: str) -> None:
    error(edit("name: demo", f"name: {name}  " + MARK), "name", fragment)


def test_valid_names() -> None:
    for name in ("a", "private_", "Plant_2", "a__b", "x" * 40):
        assert parse(edit("name: demo", f"name: {name}")).name == name


# --- errors: files -----------------------------------------------------------------------------

def test_load_spec_missing_file(tmp_path: Path) -> None:
    path = str(tmp_path / "nope.yaml")
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert info.value.file == path and "cannot read" in str(info.value)


def test_load_spec_directory(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match="cannot read"):
        load_spec(tmp_path)


def test_load_spec_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(BASE.replace("name: demo", "name: d\xe9mo").encode("latin-1"))
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert info.value.line == 1 and "not UTF-8" in str(info.value) and str(path) in str(info.value)


def test_load_spec_source_is_the_path_as_given(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(BASE)
    assert load_spec(str(path)).source == str(path)
    assert parse_spec(BASE).source == "<string>"


def test_control_characters_are_a_yaml_error() -> None:
    error(edit("  eta: 4", "  eta: 4\x01  " + MARK), "", "YAML error")


def test_deep_yaml_nesting_is_a_spec_error() -> None:
    with pytest.raises(SpecError, match="nesting"):
        parse("x: " + "[" * 5000 + "]" * 5000)
    with pytest.raises(SpecError, match="too deep"):
        parse(edit("  c: [30, 1]", "  c: " + "[" * 30 + "]" * 30))


def test_expression_safety_net(monkeypatch: pytest.MonkeyPatch) -> None:
    """sympy raising inside the builder still ends as a SpecError."""

    def broken(arg):
        raise ValueError("boom")

    monkeypatch.setitem(FUNCTIONS, "sin", broken)
    expr_module._parsed.cache_clear()           # parse results are kept per process
    error(edit('g: "1"', 'g: "2 + sin(x1)"  ' + MARK), "g", "cannot evaluate expression: boom")


# --- property-based: hostile text in every expression field ---------------------------------

FIELDS = {
    "phi": '  - ["-0.4*x1**2"]',
    "phi_n": '  - ["-0.1*x2 + (x2 - 0.5*x1**2)/(1 + x1**4)"]',
    "g": 'g: "1"',
    "d": '  d: "sin(t) + cos(t) + 2*U(t - 15)"',
    "r": '  r: "sin(0.5*t)"',
}
TOKENS = [
    "x1", "x2", "x3", "t", "U", "sin", "cos", "exp", "log", "sqrt", "atan", "tanh", "abs",
    "(", ")", "+", "-", "*", "/", "**", "^", ",", ".", " ", "0", "1", "2.5", "1e3", "10/7",
    "999999999", "1j", "__import__", "'os'", "[", "]", "{", "}", "lambda", ":", "==", "#",
    '"', "'", "\\", "\n", "\t", "&a", "*a", "!!python/object:os.system", "%", "@", "~", "yes",
    "null", "- ", "? ", "|", ">", "x1**99999999", "10**10**10",
]
token_text = st.lists(st.sampled_from(TOKENS), max_size=25).map("".join)
grammar_text = st.recursive(  # well-formed expressions, so the valid paths (and g checks) run too
    st.sampled_from(["x1", "x2", "x3", "t", "0", "1", "2.5", "10/7", "1e-3"]),
    lambda inner: st.one_of(
        st.tuples(inner, st.sampled_from(["+", "-", "*", "/", "**"]), inner).map(lambda p: "(%s%s%s)" % p),
        st.tuples(st.sampled_from([*FUNCTIONS, "U", "abs"]), inner).map(lambda p: f"{p[0]}({p[1]})"),
        inner.map(lambda e: f"-{e}"),
    ),
    max_leaves=12,
)
hostile = st.one_of(st.text(max_size=50), token_text, grammar_text)


def injected(field: str, text: str, raw: bool) -> str:
    """BASE with `text` as the value of one expression field: quoted correctly by the
    YAML dumper (the text reaches the expression parser) or pasted raw into the YAML."""
    line = FIELDS[field]
    head = line[: line.index('"') - (1 if field.startswith("phi") else 0)]
    value = text if raw else yaml.safe_dump(text, default_style='"', width=10**6).strip()
    if field.startswith("phi"):
        value = f"[{value}]"
    return edit(line, head + value)


@pytest.mark.parametrize("field", sorted(FIELDS))
@settings(max_examples=300, deadline=None)
@given(text=hostile, raw=st.booleans())
def test_hostile_expression_text_gives_spec_or_spec_error(field: str, text: str, raw: bool) -> None:
    spec_text = injected(field, text, raw)
    try:
        spec = parse(spec_text)
    except SpecError as exc:
        assert str(exc).startswith(f"{FILE}:") and "\n" not in str(exc)
    else:
        assert isinstance(spec, PlantSpec)


def test_injection_reaches_the_field() -> None:
    assert parse(injected("g", "3*x1**2 + 1", raw=False)).g == 3 * X1**2 + 1
    assert parse(injected("phi", "x1 + 1", raw=True)).phi[0] == (X1 + 1,)
    assert parse(injected("d", "U(t - 1)", raw=False)).simulation.d == unit_step(TIME - 1)
    assert parse(injected("phi_n", "x2*x1", raw=False)).phi[1] == (X1 * X2,)

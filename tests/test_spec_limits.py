"""What the spec reader rejects before any work (issue 8 items 2-4, 6, 7, 9).

Each input here used to pass the reader and fail later (a traceback, C that
does not compile, a hang, a controller that never acts). The reader now stops
it with one located line; the integrator's feasible region is a pure function,
tested without running the kernel fit, and a test shows the expensive stages
are never reached.
"""

from __future__ import annotations

import math

import pytest
import sympy as sp

from fogen.core.errors import SpecError, echo, one_line
from fogen.core.precision import Precision
from fogen.fractional import fixed_memory as scheme_defaults  # the window and margin the spec check assumes
from fogen.frontend.expr import ExprError, parse_expression
from fogen.frontend.spec import (
    MAX_HORIZON_STEPS,
    MAX_SIMULATION_STEPS,
    SOE_MODE_ESTIMATE_MAX,
    TOL_MIN,
    integrator_design_problem,
    max_horizon_steps,
    parse_spec,
    simulation_overrides,
    with_overrides,
)
from fogen.fractional.kernel import braess_estimate
from fogen.core.symbols import states

FILE = "plant.yaml"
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
  x0: [0.5, -0.5]
  t_end: 40
  h: 0.01
"""
NAMES = {str(x): x for x in states(3)}


def edit(old: str, new: str, text: str = BASE) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def rejected(text: str, key: str, *fragments: str) -> str:
    with pytest.raises(SpecError) as info:
        parse_spec(text, FILE)
    message = str(info.value)
    assert info.value.key.split(" ")[0] == key, message
    assert "\n" not in message and "Traceback" not in message
    for fragment in fragments:
        assert fragment in message, message
    return message


# --- item 2: expressions sympy makes non-smooth ----------------------------------------------

@pytest.mark.parametrize("text", ["sqrt(x1**2)", "(x1**2)**0.5", "(x1**4)**(1/4)", "(x1**2)**x1",
                                  "(x1**2)**(3/2)", "sqrt(sin(x1)**2)", "2 + sqrt((x1 - 1)**2)"])
def test_even_roots_of_even_powers_are_not_smooth(text):
    message = rejected(edit('"-0.4*x1**2"', f'"{text}"'), "phi[0][0]", "not smooth at")
    assert "x1" in message


def test_smooth_roots_stay_allowed():
    assert parse_spec(edit('"-0.4*x1**2"', '"sqrt(x1**2 + 1) + (x1**2 + 2)**x1"'), FILE).phi[0][0].has(sp.Pow)


def test_abs_never_reaches_the_derivation():
    """The expression the reader returns has only whitelisted functions."""
    with pytest.raises(ExprError, match="not smooth at x1 = 0"):
        parse_expression("sqrt(x1**2)", NAMES)


# --- items 3 and 7: constants beyond the precision's range ------------------------------------

@pytest.mark.parametrize("text, shown", [("exp(1000)*x1", "exp(1000)"), ("1e308**2*x1", "1.000e+616"),
                                         ("10**400*x1", "1.000e+400"), ("sinh(800)*x1", "sinh(800)")])
def test_constants_beyond_double_are_spec_errors(text, shown):
    message = rejected(edit('"-0.4*x1**2"', f'"{text}"'), "phi[0][0]", shown, "double precision")
    assert len(message) < 200


@pytest.mark.parametrize("old, new, key", [
    ('"-0.4*x1**2"', '"1e39*x1"', "phi[0][0]"),
    ("  eta: 4", "  eta: 1e39", "design.eta"),
    ("  x0: [0.5, -0.5]", "  x0: [0.5, -1e40]", "simulation.x0[1]"),
])
def test_constants_beyond_float_are_errors_in_float_builds(old, new, key):
    text = edit(old, new)
    assert parse_spec(text, FILE).precision == "double"                       # fine in double
    rejected(edit('g: "1"', 'g: "1"\nprecision: float', text), key, "float precision", "3.403e+38")
    spec = parse_spec(text, FILE)
    with pytest.raises(SpecError, match="float precision"):                    # the CLI's --precision
        with_overrides(spec, {"precision": "float"}, labels={"precision": "option --precision"})


def test_the_printer_refuses_constants_beyond_float():
    """The last gate for derived constants (products of spec values)."""
    from fogen.codegen.cprinter import CPrinter
    from fogen.core.errors import FogenError

    assert CPrinter("float", "r").literal(3e38).endswith("e+38f")
    with pytest.raises(FogenError, match="beyond the range of float"):
        CPrinter("float", "r").literal(1e39)
    with pytest.raises(FogenError, match="not finite"):
        CPrinter("double", "r").literal(math.inf)


# --- item 4: G_MIN -------------------------------------------------------------------------

def test_constant_gain_below_g_min_is_an_error():
    message = rejected(edit('g: "1"', 'g: "0*x1+1e-300"'), "g", "G_MIN = 1e-09", "ERR_GAIN")
    assert "1e-300" in message


def test_g_min_follows_the_precision():
    text = edit('g: "1"', 'g: "1e-7"')
    assert parse_spec(text, FILE).g == sp.Rational(1, 10**7)                  # above 1e-9 in double
    rejected(edit("name: demo", "name: demo\nprecision: float", text), "g", f"G_MIN = {Precision.FLOAT.g_min:g}")


def test_a_gain_that_can_fall_below_g_min_is_a_warning():
    spec = parse_spec(edit('g: "1"', 'g: "1e-12*(2 + sin(x1))"'), FILE)
    assert len(spec.warnings) == 1 and "G_MIN = 1e-09" in spec.warnings[0] and "ERR_GAIN" in spec.warnings[0]
    assert not parse_spec(edit('g: "1"', 'g: "2 + sin(x1)"'), FILE).warnings


# --- item 6: the integrator's feasible region (pure, no kernel fit) ---------------------------

@pytest.mark.parametrize("tol", ["1e-15", "1e-16", "1e-17", "1e-300", "1", "2"])
def test_tolerances_outside_the_range_are_rejected(tol):
    message = rejected(BASE + f"integrator:\n  tol: {tol}\n", "integrator.tol", f"{TOL_MIN:g} <= tol < 1")
    assert "got" in message


@pytest.mark.parametrize("horizon", ["1e300", "1e12", "4.1e7"])
def test_horizons_beyond_the_node_counter_are_rejected(horizon):
    rejected(BASE + f"integrator:\n  horizon: {horizon}\n", "integrator.horizon", "at most 4e+09 steps")


def test_the_mode_budget_limits_the_horizon_at_tight_tolerances():
    limit = max_horizon_steps(1e-13)
    assert 1e7 < limit < 1e8
    assert integrator_design_problem(sp.Rational(1, 2), 1, sp.Integer(int(limit * 0.99)), 1e-13) is None
    key, message = integrator_design_problem(sp.Rational(1, 2), 1, sp.Integer(int(limit * 1.01) + 1), 1e-13)
    assert key == "integrator.horizon" and "80 exponential modes" in message and f"{limit:.3g}" in message
    # the boundary is the mode estimate's
    steps = limit * 0.99
    assert braess_estimate(scheme_defaults.DEFAULT_MARGIN * steps / scheme_defaults.DEFAULT_WINDOW, 1e-13) \
        <= SOE_MODE_ESTIMATE_MAX


def test_the_default_design_and_loose_tolerances_are_feasible():
    for tol in (1e-3, 1e-6, 1e-9, 1e-12, TOL_MIN):
        assert integrator_design_problem(sp.Rational(95, 100), sp.Rational(1, 100), 10**4, tol) is None
    assert max_horizon_steps(1e-9) == MAX_HORIZON_STEPS
    assert integrator_design_problem(1, sp.Rational(1, 100), sp.Integer(10)**300, 1e-9) is None  # Heun: no kernel


def test_a_long_horizon_at_the_smallest_tolerance_is_rejected():
    rejected(BASE + "integrator:\n  tol: 1e-13\n  h: 1e-4\n  horizon: 1e4\n", "integrator.horizon",
             "1e+08 steps", "80 exponential modes")
    # default horizon (10^6 h) at the smallest tol is feasible
    assert parse_spec(BASE + "integrator:\n  tol: 1e-13\n", FILE).integrator.tol == sp.Rational(1, 10**13)


@pytest.mark.parametrize("section", ["integrator:\n  tol: 1e-300\n", "integrator:\n  tol: 1e-17\n",
                                     "integrator:\n  horizon: 1e300\n"])
def test_infeasible_designs_fail_before_any_work(section, monkeypatch, tmp_path):
    """The reader rejects the input; no kernel fit, derivation or emission runs."""
    import fogen.codegen.context as context_module
    import fogen.codegen.emit as emit_module
    import fogen.design.derive as derive_module
    import fogen.fractional.fixed_memory as fixed_memory
    import fogen.fractional.kernel as kernel
    from fogen.cli import main

    def reached(*_a, **_k):
        raise AssertionError("an expensive stage was reached")

    for module, name in ((kernel, "design_soe"), (kernel, "fit_unit"), (fixed_memory, "design_scheme"),
                         (context_module, "design_scheme"), (emit_module, "emit"), (derive_module, "derive")):
        monkeypatch.setattr(module, name, reached)
    spec = tmp_path / "plant.yaml"
    spec.write_text(BASE + section)
    for command in (["build", str(spec), "-o", str(tmp_path / "out")], ["verify", str(spec)],
                    ["simulate", str(spec), "-o", str(tmp_path / "run")]):
        assert main(command) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plant.yaml"]


@pytest.mark.slow
def test_the_corner_of_the_region_is_designable():
    """The region's promise, measured at its tightest corner (tol = TOL_MIN, the longest
    horizon the mode budget allows, a small alpha): the kernel fit succeeds within 80 modes."""
    from fogen.fractional.kernel import design_soe

    steps = max_horizon_steps(TOL_MIN)
    soe = design_soe(0.01, 4.0, scheme_defaults.DEFAULT_MARGIN * steps, TOL_MIN, min_modes=16)
    assert soe.modes <= 80 and soe.max_rel_err <= TOL_MIN


# --- item 7: simulation length ---------------------------------------------------------------

def test_simulations_are_bounded_in_steps():
    rejected(edit("  h: 0.01", "  h: 1e-12"), "simulation.h", "4e+13 steps", f"{MAX_SIMULATION_STEPS:.0e}")
    spec = parse_spec(BASE, FILE)
    with pytest.raises(SpecError, match="at most 1e\\+06 steps") as info:
        simulation_overrides(spec, h="1e-12", labels={"simulation.h": "option --step"})
    assert "simulation.h (option --step)" in str(info.value) and info.value.line is None


@pytest.mark.parametrize("t_end, h, fragment", [
    ("inf", None, "finite"), ("nan", None, "finite"), (None, "inf", "finite"), ("-1", None, "> 0"),
    ("2", "5", "larger than t_end"), ("1e-9", None, "larger than t_end"), ("x1", None, "expected a number"),
    ("1/0", None, "expected a number"),
])
def test_simulation_overrides_get_the_readers_checks(t_end, h, fragment):
    spec = parse_spec(BASE, FILE)
    with pytest.raises(SpecError) as info:
        simulation_overrides(spec, t_end=t_end, h=h, labels={"simulation.t_end": "option --t-end",
                                                            "simulation.h": "option --step"})
    message = str(info.value)
    assert fragment in message and "\n" not in message and "option --" in message


def test_overrides_stay_exact():
    spec = simulation_overrides(parse_spec(BASE, FILE), t_end="1/3", h="1/300")
    assert spec.simulation.t_end == sp.Rational(1, 3) and spec.integrator.h == sp.Rational(1, 300)


def test_two_sampling_periods_are_refused():
    """integrator.h 0.002 with simulation.h 0.01: build shipped h = 0.002 while simulate, sweep and
    tune ran h = 0.01 without a word. Now one located line; equal periods, or either alone, pass."""
    message = rejected(BASE + "integrator:\n  h: 0.002\n", "integrator.h", "h = 0.002 differs from simulation.h = 0.01")
    assert message.startswith(f"{FILE}:{BASE.count(chr(10)) + 2}: integrator.h: ")
    assert parse_spec(BASE + "integrator:\n  h: 0.01\n", FILE).integrator.h == sp.Rational(1, 100)
    alone = BASE[:BASE.index("simulation:")] + "integrator:\n  h: 0.002\n"
    assert parse_spec(alone, FILE).integrator.h == sp.Rational(1, 500)


def test_a_step_override_moves_both_periods():
    """--step (and a sweep's h) sets integrator.h too when the spec gives it; an override of
    simulation.h alone is the same mismatch as in the file, named by its origin."""
    spec = parse_spec(BASE + "integrator:\n  h: 0.01\n", FILE)
    run = simulation_overrides(spec, h="0.005", labels={"simulation.h": "option --step"})
    assert run.simulation.h == run.integrator.h == sp.Rational(1, 200)
    with pytest.raises(SpecError, match=r"integrator.h: the controller's sampling period h = 0.01 differs from "
                                        r"simulation.h = 0.005.*\(with option --step\)"):
        with_overrides(spec, {"simulation.h": "0.005"}, labels={"simulation.h": "option --step"})


# --- item 9: names and what messages echo ------------------------------------------------------

@pytest.mark.parametrize("name", ["_", "_a", "_A", "__x"])
def test_names_must_not_start_with_an_underscore(name):
    rejected(edit("name: demo", f"name: {name}"), "name", "starts with '_'")


def test_a_key_with_a_newline_gives_one_line():
    message = rejected(edit("  eta: 4", '  eta: 4\n  "e\\nta": 4'), "design.e\nta", "unknown key 'e\\nta'")
    assert message.count("\n") == 0


def test_escape_bytes_in_the_name_are_escaped():
    message = rejected(edit("name: demo", 'name: "a\\e[31mb"'), "name", "not a C identifier")
    assert "\x1b" not in message and "\\x1b" in message


def test_a_file_name_with_a_newline_is_escaped():
    with pytest.raises(SpecError) as info:
        parse_spec(edit("alpha: 0.95", "alpha: 2"), "bad\nname.yaml")
    assert str(info.value).startswith("bad\\nname.yaml:2: alpha:")


def test_huge_numbers_are_not_echoed_in_full():
    message = rejected(edit('"-0.4*x1**2"', '"(10**999)**5*x1"'), "phi[0][0]", "too large")
    assert len(message) < 150


def test_a_5000_digit_literal_gets_fogens_message():
    message = rejected(edit('"-0.4*x1**2"', '"' + "1" * 5000 + '*x1"'), "phi[0][0]", "5000 digits")
    assert "set_int_max_str_digits" not in message and len(message) < 150


def test_echo_escapes_and_truncates():
    assert echo("a\nb\x1bc\u202e") == "a\\nb\\x1bc\\u202e"
    assert echo("x" * 100) == "x" * 37 + "..."
    assert one_line("a\n  b\tc") == "a b c"
    assert len(one_line("y" * 10_000)) == 600

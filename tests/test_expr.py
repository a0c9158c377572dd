"""The whitelisted expression parser: exact results, rejections, hostile input."""

from __future__ import annotations

import os

import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from fogen.frontend.expr import (
    constant_out_of_range,
    MAX_DEPTH,
    MAX_LENGTH,
    ExprError,
    UnknownNameError,
    parse_expression,
    parse_number,
)
from fogen.core.precision import Precision
from fogen.core.symbols import TIME, state, unit_step

X1, X2 = state(1), state(2)
STATES = {"x1": X1, "x2": X2}
SIGNALS = {"t": TIME}


def parse(text: str) -> sp.Expr:
    return parse_expression(text, STATES)


def rejected(text: str, names=STATES, allow_step: bool = False) -> str:
    with pytest.raises(ExprError) as info:
        parse_expression(text, names, allow_step=allow_step)
    message = str(info.value)
    assert "\n" not in message and len(message) < 300
    return message


# --- exact results -------------------------------------------------------------------------

@pytest.mark.parametrize(
    "text, expected",
    [
        ("-0.4*x1**2", -sp.Rational(2, 5) * X1**2),
        ("-0.1*x2 + (x2 - 0.5*x1**2)/(1 + x1**4)",
         -sp.Rational(1, 10) * X2 + (X2 - sp.Rational(1, 2) * X1**2) / (1 + X1**4)),
        ("10/7*(x1 - x1**3)", sp.Rational(10, 7) * (X1 - X1**3)),
        ("-100/7*x2", -sp.Rational(100, 7) * X2),
        ("2**-1", sp.Rational(1, 2)),
        ("+x1 - -x2", X1 + X2),
        ("1e-3*x1", sp.Rational(1, 1000) * X1),
        ("1.5E2", sp.Integer(150)),
        (".5 + 5.", sp.Rational(11, 2)),
        ("1_000.000_1", sp.Rational("1000.0001")),
        ("0x10", sp.Integer(16)),
        ("sqrt(x1**2 + 1)", sp.sqrt(X1**2 + 1)),
        ("atan(x1) + tanh(x2) + exp(log(2))", sp.atan(X1) + sp.tanh(X2) + 2),
        ("sin(x1)*cos(x2)/tan(x1) + sinh(x1) - cosh(x2)",
         sp.sin(X1) * sp.cos(X2) / sp.tan(X1) + sp.sinh(X1) - sp.cosh(X2)),
        ("x1**x2", X1**X2),
        ("7", sp.Integer(7)),
    ],
)
def test_parses_to_exact_sympy(text: str, expected: sp.Expr) -> None:
    assert sp.simplify(parse(text) - expected) == 0
    assert parse(text) == expected


def test_decimal_literal_is_exact_not_binary_float() -> None:
    value = parse("0.1")
    assert value == sp.Rational(1, 10)
    assert not parse("0.1*x1 + 2.675").atoms(sp.Float)


def test_unit_step_only_when_allowed() -> None:
    d = parse_expression("sin(t) + cos(t) + 2*U(t - 15)", SIGNALS, allow_step=True)
    assert d == sp.sin(TIME) + sp.cos(TIME) + 2 * unit_step(TIME - 15)
    assert "not smooth" in rejected("U(x1)")
    assert "exactly one argument" in rejected("U(t, 1)", SIGNALS, allow_step=True)
    assert "U(...)" in rejected("2*U", SIGNALS, allow_step=True)


def test_parse_number() -> None:
    assert parse_number("0.95") == sp.Rational(19, 20)
    assert parse_number("-2") == -2
    assert parse_number("10/7") == sp.Rational(10, 7)
    assert isinstance(parse_number("1e-3"), sp.Rational)
    with pytest.raises(ExprError, match="not a rational number"):
        parse_number("sqrt(2)")
    with pytest.raises(UnknownNameError):
        parse_number("x1")


# --- rejections ----------------------------------------------------------------------------

@pytest.mark.parametrize(
    "text, fragment",
    [
        ("x1^2", "use ** for powers"),
        ("x1.real", "attribute access"),
        ("x1[0]", "indexing"),
        ("x1 < 2", "comparisons"),
        ("x1 and x2", "'and'/'or'"),
        ("lambda: 1", "lambda"),
        ("[x for x in (1, 2)]", "comprehensions"),
        ("'abc'", "strings"),
        ("x1 if x2 else 1", "conditional"),
        ("x1 // 2", "use /"),
        ("x1 % 2", "'%'"),
        ("~x1", "'~'"),
        ("(x1, x2)", "tuples"),
        ("sin(x=x1)", "keyword arguments"),
        ("sin(*x1)", "unpacking"),
        ("sin(x1, x2)", "exactly one argument"),
        ("sin()", "exactly one argument"),
        ("sin(x1)(x2)", "named function"),
        ("erf(x1)", "unknown function 'erf'"),
        ("x1(2)", "not a function"),
        ("f" * 500 + "(x1)", "unknown function 'fffff"),
        ("sin + 1", "is a function"),
        ("abs(x1)", "not smooth"),
        ("Abs(x1)", "not smooth"),
        ("sign(x1)", "not smooth"),
        ("Heaviside(x1)", "not smooth"),
        ("Max(x1, x2)", "not smooth"),
        ("Min(x1, x2)", "not smooth"),
        ("1j*x1", "complex numbers"),
        ("True", "not allowed"),
        ("1/0", "undefined"),
        ("log(0)", "undefined"),
        ("x1/(x2 - x2)", "undefined"),
        ("sqrt(-2)", "complex"),
        ("(-8)**(1/3)", "complex"),
        ("log(-1)", "complex"),
        ("", "empty"),
        ("x1 +", "syntax error"),
        ("1\x00", "syntax error"),
        ("1e400", "range of double"),
        ("1e-400", "range of double"),
    ],
)
def test_rejections(text: str, fragment: str) -> None:
    assert fragment in rejected(text)


def test_unknown_name_carries_the_name() -> None:
    with pytest.raises(UnknownNameError) as info:
        parse("x1 + x3")
    assert info.value.name == "x3"


def test_import_is_rejected_without_side_effect(tmp_path, monkeypatch) -> None:
    marker = tmp_path / "pwned"

    def forbidden(*args, **kwargs):
        raise AssertionError("the parser executed code")

    monkeypatch.setattr(os, "system", forbidden)
    for text in (f"__import__('os').system('touch {marker}')", "__import__('os')", "eval('1')", "exec('1')"):
        message = rejected(text)
        assert "attribute access" in message or "unknown function" in message
    assert not marker.exists()


@pytest.mark.parametrize(
    "text",
    ["x1**99999999", "10**10**10", "2**0.5**-30", "(x1**1000)**1000", "9**999*9**999", "x1**exp(10)",
     "+".join(f"1/(9**999+{k})" for k in range(600))],
)
def test_huge_powers_and_numbers_are_rejected_quickly(text: str) -> None:
    # the size guard fires before sympy computes the number (computing any of these would
    # not finish): the message is the guard's, so no exact power was ever formed
    message = rejected(text[:MAX_LENGTH])
    assert "too large" in message


@pytest.mark.parametrize(
    "text",
    ["-" * 5000 + "1", "(" * 300 + "1" + ")" * 300, "+".join(["x1"] * 3000),
     "sin(" * (MAX_DEPTH + 1) + "x1" + ")" * (MAX_DEPTH + 1), "2**" * 2000 + "2"],
)
def test_deep_nesting_is_an_expr_error(text: str) -> None:
    assert "nested" in rejected(text)


def test_long_sums_within_the_depth_limit_parse() -> None:
    assert parse("+".join(["x1"] * 800)) == 800 * X1


def test_length_limit() -> None:
    assert "too long" in rejected("1" + "+1" * MAX_LENGTH)


# --- property-based ------------------------------------------------------------------------

TOKENS = [
    "x1", "x2", "x3", "t", "U", "sin", "cos", "tan", "exp", "log", "sqrt", "sinh", "cosh",
    "tanh", "atan", "abs", "(", ")", "+", "-", "*", "/", "**", "^", ",", ".", " ", "0", "1",
    "2.5", "1e3", "1e400", "10/7", "999999999", "1_0", "0x1F", "1j", "__import__", "'os'",
    "[", "]", "lambda", ":", "==", "if", "else", "for", "in", "not", "and", ";", "{", "}",
    "@", "%", "~", "//", "\n", "#", '"', "\\", "\x00", "é", "x1**99999999", "10**10**10",
    "exp(exp(100))", "1e308", "sqrt(x1**2)", "(x1**2)**", "\x1b", "9" * 40,
]
token_text = st.lists(st.sampled_from(TOKENS), max_size=30).map("".join)


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.text(max_size=60), token_text), st.booleans())
def test_any_text_gives_expr_or_expr_error(text: str, allow_step: bool) -> None:
    try:
        result = parse_expression(text, {**STATES, **SIGNALS}, allow_step=allow_step)
    except ExprError as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(result, sp.Expr)
        assert result.free_symbols <= {X1, X2, TIME}
        assert not result.has(sp.Abs, sp.sign)                  # only smooth functions survive
        assert constant_out_of_range(result, Precision.DOUBLE) is None


@pytest.mark.parametrize("text", ["sin(exp(exp(100))) + 1 + x1", "exp(exp(10))*x1", "log(exp(exp(1000)))*x1",
                                  "atan(tan(10**300))*x1"])
def test_huge_constants_fail_fast_inside_functions(text: str) -> None:
    """sympy would evaluate sin(exp(exp(100))) + 1 forever (e^100 digits of pi): the
    argument is judged in double first. sympy's own internal errors become ExprError."""
    with pytest.raises(ExprError) as info:
        parse_expression(text, STATES)
    assert "\n" not in str(info.value) and len(str(info.value)) < 200


@settings(max_examples=200, deadline=None)
@given(st.from_regex(r"\A(0|[1-9][0-9]{0,11})(\.[0-9]{0,12})?([eE][-+]?[0-9]{1,2})?\Z"))
def test_decimal_literals_are_exact(text: str) -> None:
    assert parse_number(text) == sp.Rational(text)

"""Whitelisted expression parser: spec text -> exact sympy expression.

Spec expressions are untrusted. The text is parsed with `ast.parse(...,
mode="eval")` and the syntax tree is walked against an explicit whitelist;
sympy objects are built here node by node. Nothing is ever eval'd,
sympify'd or lambdify'd, so a hostile string can only produce an ExprError.

Accepted: numbers (kept exact: the literal `0.4` becomes Rational(2, 5) from
its text), the names given by the caller, `+ - * / **`, unary `+`/`-`,
parentheses, the smooth functions in FUNCTIONS and, where the caller allows
it, the unit step `U(...)`. Size guards (text length, nesting depth, size of
exponents and of exact numbers) keep parsing fast on any input.
"""

from __future__ import annotations

import ast
import math
import re
import warnings
from collections.abc import Callable, Mapping
from functools import lru_cache

import sympy as sp

from fogen.core.errors import echo, one_line
from fogen.core.functions import BY_SYMPY, SPEC_FUNCTIONS
from fogen.core.precision import Precision
from fogen.core.symbols import unit_step

MAX_LENGTH = 10_000          # characters of expression text
MAX_DEPTH = 60               # nesting of parentheses, calls, unary ops and powers
MAX_EXPONENT = 1000          # |constant exponent| allowed in a power
MAX_NUMBER_BITS = 4096       # size of any exact number (numerator or denominator)
MAX_LITERAL_DIGITS = 1300    # digits in one number literal (4096 bits are 1234 digits)

FUNCTIONS: dict[str, Callable[[sp.Expr], sp.Expr]] = {name: f.sympy for name, f in SPEC_FUNCTIONS.items()}
STEP = "U"
NON_SMOOTH = frozenset({
    "U", "abs", "Abs", "fabs", "sign", "sgn", "Heaviside", "heaviside", "step",
    "Max", "Min", "max", "min", "floor", "ceil", "ceiling", "round", "trunc",
    "sat", "mod", "fmod",
})

_UNDEFINED = (sp.zoo, sp.nan, sp.oo, sp.S.NegativeInfinity)
_DIGIT_RUN = re.compile(r"[0-9][0-9_]*")
_FLOAT_LITERAL = re.compile(r"(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?")

_FORBIDDEN: dict[type, str] = {
    ast.BitXor: "'^' is not a power: use ** for powers",
    ast.FloorDiv: "'//' is not allowed: use /",
    ast.Mod: "'%' is not allowed",
    ast.MatMult: "'@' is not allowed",
    ast.LShift: "'<<' is not allowed",
    ast.RShift: "'>>' is not allowed",
    ast.BitOr: "'|' is not allowed",
    ast.BitAnd: "'&' is not allowed",
    ast.Invert: "'~' is not allowed",
    ast.Not: "'not' is not allowed",
    ast.Attribute: "attribute access ('.') is not allowed",
    ast.Subscript: "indexing ('[...]') is not allowed",
    ast.Compare: "comparisons are not allowed",
    ast.BoolOp: "'and'/'or' are not allowed",
    ast.IfExp: "conditional expressions are not allowed",
    ast.Lambda: "lambda is not allowed",
    ast.NamedExpr: "':=' is not allowed",
    ast.ListComp: "comprehensions are not allowed",
    ast.SetComp: "comprehensions are not allowed",
    ast.DictComp: "comprehensions are not allowed",
    ast.GeneratorExp: "comprehensions are not allowed",
    ast.List: "lists are not allowed in an expression",
    ast.Tuple: "tuples are not allowed in an expression",
    ast.Set: "sets are not allowed in an expression",
    ast.Dict: "dicts are not allowed in an expression",
    ast.JoinedStr: "strings are not allowed in an expression",
    ast.Starred: "'*' unpacking is not allowed",
    ast.Await: "'await' is not allowed",
    ast.Yield: "'yield' is not allowed",
    ast.YieldFrom: "'yield' is not allowed",
}


class ExprError(ValueError):
    """The expression text is not acceptable; the message says why (one line)."""


class UnknownNameError(ExprError):
    """A name that is neither an allowed variable nor a function.

    Callers know which names their field may use and rephrase the message."""

    def __init__(self, name: str):
        self.name = name
        super().__init__(f"unknown name '{echo(name)}'")


def parse_expression(text: str, names: Mapping[str, sp.Symbol], allow_step: bool = False) -> sp.Expr:
    """Parse `text` into an exact sympy expression over the symbols in `names`.

    `allow_step` permits the unit step U(...). Raises ExprError for anything
    outside the grammar, for undefined or complex constants and for inputs
    exceeding the size guards; never raises anything else for a str input.
    """
    if len(text) > MAX_LENGTH:
        raise ExprError(f"expression is too long ({len(text)} characters; at most {MAX_LENGTH})")
    return _parsed(text, tuple(sorted(names.items())), allow_step)


@lru_cache(maxsize=4096)
def _parsed(text: str, names: tuple[tuple[str, sp.Symbol], ...], allow_step: bool) -> sp.Expr:
    """parse_expression, kept per process by (text, names, allow_step): a sympy expression is
    immutable, and a spec is read again with the same texts (overrides, every sweep case);
    a refusal is not kept (it raises again)."""
    if not text.strip():
        raise ExprError("expression is empty")
    tree = _parse_ast(text)
    names = dict(names)
    builder = _Builder(text, names, allow_step)
    try:
        expr = builder.build(tree.body, 0)
    except RecursionError:
        raise ExprError("expression is too deeply nested") from None
    except ExprError:
        raise
    except Exception as exc:  # sympy's automatic evaluation giving up (ValueError, ArithmeticError, its own bugs)
        raise ExprError(f"cannot evaluate expression: {one_line(exc, 120)}") from None
    try:
        _check_result(expr, allow_step)
    except ExprError:
        raise
    except Exception as exc:
        raise ExprError(f"cannot evaluate expression: {one_line(exc, 120)}") from None
    return expr


def parse_number(text: str) -> sp.Rational:
    """Parse a constant such as `0.95`, `-2`, `1e-3` or `10/7` into an exact Rational."""
    value = parse_expression(text, {})
    if not isinstance(value, sp.Rational):
        raise ExprError(f"'{echo(text)}' is not a rational number")
    return value


def _parse_ast(text: str) -> ast.Expression:
    """ast.parse with every failure mode turned into an ExprError."""
    longest = max((len(run) for run in _DIGIT_RUN.findall(text)), default=0)
    if longest > MAX_LITERAL_DIGITS:   # before Python's own int-conversion limit speaks
        raise ExprError(f"a number literal is too long ({longest} digits; at most {MAX_LITERAL_DIGITS})")
    try:
        with warnings.catch_warnings():  # e.g. "invalid escape sequence": the text is data, not code
            warnings.simplefilter("ignore")
            return ast.parse(text, mode="eval")
    except SyntaxError as exc:
        where = f" at column {exc.offset}" if exc.offset else ""
        raise ExprError(f"syntax error{where}: {one_line(exc.msg, 120)}") from None
    except (MemoryError, RecursionError):
        raise ExprError("expression is too deeply nested") from None
    except ValueError as exc:
        raise ExprError(f"syntax error: {one_line(exc, 120)}") from None


class _Builder:
    """Walks a whitelisted Python AST and builds the sympy expression."""

    def __init__(self, text: str, names: Mapping[str, sp.Symbol], allow_step: bool):
        self.text = text
        self.names = names
        self.allow_step = allow_step

    def build(self, node: ast.AST, depth: int) -> sp.Expr:
        if depth > MAX_DEPTH:
            raise ExprError(f"expression is too deeply nested (more than {MAX_DEPTH} levels)")
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
            return self._sum(node, depth)
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Mult, ast.Div)):
            return self._product(node, depth)
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            return self._power(node, depth)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            operand = self.build(node.operand, depth + 1)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.Constant):
            return self._constant(node)
        if isinstance(node, ast.Name):
            return self._name(node.id)
        if isinstance(node, ast.Call):
            return self._call(node, depth)
        raise ExprError(_forbidden_message(node))

    def _sum(self, node: ast.BinOp, depth: int) -> sp.Expr:
        first, tail = _chain(node, (ast.Add, ast.Sub))
        terms = [self.build(first, depth + 1)]
        for op, right in tail:
            term = self.build(right, depth + 1)
            terms.append(-term if isinstance(op, ast.Sub) else term)
        _guard_sum(terms)
        return _check_size(sp.Add(*terms))

    def _product(self, node: ast.BinOp, depth: int) -> sp.Expr:
        first, tail = _chain(node, (ast.Mult, ast.Div))
        factors = [self.build(first, depth + 1)]
        for op, right in tail:
            factor = self.build(right, depth + 1)
            factors.append(sp.Pow(factor, -1) if isinstance(op, ast.Div) else factor)
        _guard_product(factors)
        return _check_size(sp.Mul(*factors))

    def _power(self, node: ast.BinOp, depth: int) -> sp.Expr:
        base = self.build(node.left, depth + 1)
        exponent = self.build(node.right, depth + 1)
        _check_exponent(base, exponent)
        result = sp.Pow(base, exponent)
        if result.is_Pow and result.exp.is_Rational and abs(result.exp) > MAX_EXPONENT:
            raise ExprError(f"exponent {echo(result.exp)} is too large (|exponent| <= {MAX_EXPONENT})")
        return _check_size(result)

    def _constant(self, node: ast.Constant) -> sp.Expr:
        value = node.value
        if type(value) is int:
            if value.bit_length() > MAX_NUMBER_BITS:
                raise ExprError("integer literal is too large")
            return sp.Integer(value)
        if type(value) is float:
            return _decimal_literal(ast.get_source_segment(self.text, node) or "")
        if type(value) is complex:
            raise ExprError("complex numbers are not allowed")
        if isinstance(value, (str, bytes)):
            raise ExprError("strings are not allowed in an expression")
        raise ExprError(f"'{value!r}' is not allowed in an expression")

    def _name(self, name: str) -> sp.Expr:
        if name in self.names:
            return self.names[name]
        if name == STEP and self.allow_step:
            raise ExprError("U is a function: write U(...)")
        if name in NON_SMOOTH:
            raise ExprError(_non_smooth_message(name))
        if name in FUNCTIONS:
            raise ExprError(f"'{name}' is a function: write {name}(...)")
        raise UnknownNameError(name)

    def _call(self, node: ast.Call, depth: int) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            if isinstance(node.func, ast.Attribute):
                raise ExprError(_FORBIDDEN[ast.Attribute])
            raise ExprError("only calls of a named function, such as sin(x1), are allowed")
        name = node.func.id
        function = self._function(name)
        if node.keywords:
            raise ExprError(f"keyword arguments are not allowed in {name}(...)")
        if any(isinstance(arg, ast.Starred) for arg in node.args):
            raise ExprError(_FORBIDDEN[ast.Starred])
        if len(node.args) != 1:
            raise ExprError(f"{name} takes exactly one argument, got {len(node.args)}")
        argument = _check_finite(self.build(node.args[0], depth + 1))
        return _check_finite(_check_size(function(argument)))

    def _function(self, name: str) -> Callable[[sp.Expr], sp.Expr]:
        if name in FUNCTIONS:
            return FUNCTIONS[name]
        if name == STEP and self.allow_step:
            return unit_step
        if name in NON_SMOOTH:
            raise ExprError(_non_smooth_message(name))
        if name in self.names:
            raise ExprError(f"'{name}' is a variable, not a function")
        allowed = ", ".join([*FUNCTIONS, *([STEP] if self.allow_step else [])])
        raise ExprError(f"unknown function '{echo(name)}'; allowed functions: {allowed}")


def _chain(node: ast.BinOp, ops: tuple[type, ...]) -> tuple[ast.AST, list[tuple[ast.operator, ast.AST]]]:
    """Flatten a left-associative chain a op b op c ... without recursion."""
    tail = []
    while isinstance(node, ast.BinOp) and isinstance(node.op, ops):
        tail.append((node.op, node.right))
        node = node.left
    tail.reverse()
    return node, tail


def _non_smooth_message(name: str) -> str:
    if name == STEP:
        return "U (the unit step) is not smooth: it is allowed only in d and r"
    return f"'{name}' is not smooth and is not allowed; allowed functions: {', '.join(FUNCTIONS)}"


def _forbidden_message(node: ast.AST) -> str:
    for kind in (type(node), type(getattr(node, "op", None))):
        if kind in _FORBIDDEN:
            return _FORBIDDEN[kind]
    return f"'{type(node).__name__}' is not allowed in an expression"


def _decimal_literal(source: str) -> sp.Rational:
    """Exact Rational of a float literal's source text (never via a binary float)."""
    digits = source.replace("_", "")
    match = _FLOAT_LITERAL.fullmatch(digits)
    if not match:
        raise ExprError(f"cannot read number '{echo(source)}'")
    whole, frac, exp = match.group(1), match.group(2) or "", match.group(3) or "0"
    if not math.isfinite(float(digits)) or (float(digits) == 0 and (whole + frac).strip("0")):
        raise ExprError(f"number '{echo(source)}' is outside the range of double precision")
    mantissa = int(whole + frac or "0")
    scale = int(exp) - len(frac)
    value = sp.Rational(mantissa * 10**scale) if scale >= 0 else sp.Rational(mantissa, 10**-scale)
    return _check_size(value)


def _check_exponent(base: sp.Expr, exponent: sp.Expr) -> None:
    """Reject powers that are too large to compute before sympy computes them."""
    if not exponent.is_number:
        return
    try:
        size = abs(float(exponent))
    except TypeError:  # a complex constant
        size = math.inf
    if not size <= MAX_EXPONENT:
        raise ExprError(f"exponent {echo(exponent)} is too large (|exponent| <= {MAX_EXPONENT})")
    if base.is_Rational and exponent.is_Rational:
        bits = max(base.p.bit_length(), base.q.bit_length()) * size
        if bits > MAX_NUMBER_BITS:
            raise ExprError(f"number {echo(base)}**{echo(exponent)} is too large")


def _guard_sum(terms: list[sp.Expr]) -> None:
    """Before sympy adds exact fractions: their common denominator must stay small.

    Rational coefficients of the terms (and of flattened sub-sums) are what
    sympy combines; the lcm of their denominators bounds the result's size."""
    common = 1
    for term in terms:
        for part in term.args if term.is_Add else (term,):
            coeff = part.as_coeff_Mul()[0]
            if coeff.is_Rational:
                common = math.lcm(common, int(coeff.q))
                if common.bit_length() > MAX_NUMBER_BITS:
                    raise ExprError("the exact fractions in this sum are too large")


def _guard_product(factors: list[sp.Expr]) -> None:
    """Before sympy multiplies exact numbers: their total size must stay small."""
    bits = 0
    for factor in factors:
        for part in factor.args if factor.is_Mul else (factor,):
            if part.is_Rational:
                bits += part.p.bit_length() + part.q.bit_length()
    if bits > MAX_NUMBER_BITS:
        raise ExprError("the exact numbers in this product are too large")


def _check_finite(expr: sp.Expr) -> sp.Expr:
    """A constant function argument or value must be a finite double before sympy builds
    on it: sympy's automatic evaluation of, e.g., sin(exp(exp(100))) + 1 needs e^100
    digits of pi and never returns."""
    if expr.is_number and math.isinf(_double_value(expr)):
        raise ExprError(f"the constant {show_constant(expr)} is beyond the range of double precision "
                        f"(|value| <= {Precision.DOUBLE.max_finite:.4g})")
    return expr


def _check_size(expr: sp.Expr) -> sp.Expr:
    """Exact numbers stay below MAX_NUMBER_BITS; new ones appear at the top level."""
    for part in (expr, *expr.args):
        if part.is_Rational and max(part.p.bit_length(), part.q.bit_length()) > MAX_NUMBER_BITS:
            raise ExprError("a number in the expression is too large")
    return expr


def _check_result(expr: sp.Expr, allow_step: bool = False) -> None:
    """The expression must be finite and real wherever it is a constant, every
    constant must be a finite double, and it must be smooth: sympy turns an even
    root of an even power of a real variable into Abs (sqrt(x1**2) = |x1|)."""
    if expr.has(*_UNDEFINED):
        raise ExprError("expression is undefined (division by zero, log(0) or similar)")
    if expr.has(sp.I) or any(
        p.base.is_number and _double_value(p.base) < 0 and not p.exp.is_integer for p in expr.atoms(sp.Pow)
    ):
        raise ExprError("expression has a complex (non-real) constant, e.g. sqrt of a negative number")
    _check_smooth(expr, allow_step)
    _check_constants(expr)


_SMOOTH_CLASSES = frozenset(BY_SYMPY)


def _check_smooth(expr: sp.Expr, allow_step: bool) -> None:
    """Only the whitelisted functions (and U where allowed) may remain after sympy's
    automatic simplification."""
    for node in sp.preorder_traversal(expr):
        if not isinstance(node, sp.Function) or type(node) in _SMOOTH_CLASSES:
            continue
        if allow_step and isinstance(node, sp.Heaviside):
            continue
        arg = echo(node.args[0]) if node.args else ""
        if isinstance(node, sp.Abs):
            raise ExprError(f"the expression equals |{arg}| (sympy simplifies an even root of an even power, "
                            f"e.g. sqrt(x1**2) = |x1|), which is not smooth at {arg} = 0; write it without "
                            "the root (e.g. sqrt(x1**2 + 1))")
        raise ExprError(f"the expression simplifies to {echo(type(node).__name__)}({arg}), which is not smooth "
                        f"and is not allowed; allowed functions: {', '.join(FUNCTIONS)}")


def _check_constants(expr: sp.Expr) -> None:
    """Every constant (sub)expression is a finite double: C evaluates each one."""
    problem = constant_out_of_range(expr, Precision.DOUBLE)
    if problem is not None:
        raise ExprError(problem)


def constant_out_of_range(expr: sp.Expr, precision: Precision) -> str | None:
    """Why a constant subexpression of `expr` cannot be a value of `precision`
    (beyond its largest finite number: C would print inf), else None. A tiny
    constant that underflows to 0 is left alone (IEEE behaviour, as in C)."""
    bound = precision.max_finite
    for node in sp.preorder_traversal(expr):
        if node.is_Symbol or not node.is_number:
            continue
        value = _double_value(node)
        if math.isnan(value):
            continue  # complex or undefined constants are reported by _check_result
        if math.isinf(value) or abs(value) > bound:
            return (f"the constant {show_constant(node)} is beyond the range of {precision.value} precision "
                    f"(|value| <= {bound:.4g})")
    return None


_NUMERIC = {cls: f.numeric for cls, f in BY_SYMPY.items()}


def _double_value(node: sp.Expr) -> float:
    """A constant evaluated bottom-up in double precision, as C would: overflow gives
    inf, a domain error nan. Never asks sympy for an exact value (sin(exp(exp(100)))
    would need e^100 digits)."""
    try:
        if node.is_Rational:
            try:
                return node.p / node.q
            except OverflowError:
                return math.copysign(math.inf, node.p)
        if node.is_Atom:
            return float(node)
        args = [_double_value(a) for a in node.args]
        if node.is_Add:
            return math.fsum(args) if all(map(math.isfinite, args)) else sum(args)
        if node.is_Mul:
            return math.prod(args)
        if node.is_Pow:
            return math.pow(*args)
        if type(node) in _NUMERIC:
            return _NUMERIC[type(node)](*args)
        return math.nan            # not a spec function: judged by the other checks
    except OverflowError:
        return math.inf
    except (ValueError, TypeError, ZeroDivisionError, ArithmeticError):
        return math.nan


def show_constant(node: sp.Expr) -> str:
    """A constant as a message shows it: as written if short, else its magnitude."""
    text = str(node)
    if len(text) <= 30:
        return echo(text)
    try:
        return echo(sp.N(node, 4), 30)
    except (TypeError, ValueError, ArithmeticError):
        return echo(text, 30)

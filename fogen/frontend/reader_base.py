"""The spec reader's plumbing, shared by its section modules: `_ReaderBase` locates every
failure (a SpecError naming file, dotted key and YAML line, or the option a value came
from) and reads the typed leaves of the tree (mappings with known keys, lists, numbers as
exact rationals, choices, flags, expressions through the whitelist parser of
fogen.frontend.expr with the names a `_Field` allows), and records every value read for
the precision check; the small message helpers (`_kind`, `_indexed`, ...) live here too.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from collections.abc import Mapping
from typing import Any, NoReturn

import sympy as sp

from fogen.core.errors import SpecError
from fogen.core.symbols import TIME, states
from fogen.frontend.expr import ExprError, UnknownNameError, parse_expression, parse_number
from fogen.frontend.yaml_tree import TAG, Scalar, shorten


_STATE_NAME = re.compile(r"x([1-9][0-9]*)")
_PARENT = re.compile(r"(\[\d+\]|\.?[^.\[\]]+)$")   # last component of a dotted path
_INF_NAN = re.compile(r"[-+]?\.?(inf|nan)", re.IGNORECASE)


# --- validation -------------------------------------------------------------------------

@dataclass(frozen=True)
class _Field:
    """What one expression field may contain, and how messages name it."""

    label: str                          # "phi_2", "g", "d"
    variables: tuple[sp.Symbol, ...]    # the names it may use
    n: int                              # number of states
    allow_step: bool = False            # U(...) allowed (d and r only)
    strict_feedback: bool = False       # phi_i: x_j with i < j <= n breaks strict feedback

    def unknown_name(self, name: str) -> str:
        """The message for a name outside this field's variables."""
        allowed = ", ".join(str(v) for v in self.variables)
        state = _STATE_NAME.fullmatch(name)
        if state and int(state.group(1)) > self.n:
            return f"'{name}' is not a state: the plant has n = {self.n} states ({_state_list(self.n)})"
        if state and self.strict_feedback:
            return f"{name} violates strict feedback: {self.label} may use {allowed} only"
        if state:
            return f"{self.label} cannot depend on the state: it may use {allowed} only"
        if name == "t" and TIME not in self.variables:
            return f"t is not allowed in {self.label}: the plant is time-invariant; t may appear only in d and r"
        return f"unknown name '{shorten(name)}': {self.label} may use {allowed}"


class _ReaderBase:
    """Located failures and typed leaves of the plain tree; the first problem raises SpecError."""

    def __init__(self, source: str, lines: dict[str, int], root_line: int,
                 overridden: Mapping[str, str] | None = None):
        self.source = source
        self.lines = lines
        self.root_line = root_line
        self.overridden = dict(overridden or {})   # dotted path -> where its value came from ("option --t-end")
        self.values: list[tuple[str, sp.Expr]] = []  # every number and expression read, for the precision check

    # -- plumbing --

    def line(self, path: str) -> int:
        """The YAML line of `path`, or of its nearest recorded parent."""
        while path not in self.lines:
            parent = _PARENT.sub("", path, count=1)
            if not path or parent == path:
                return self.root_line
            path = parent
        return self.lines[path]

    def fail(self, path: str, message: str, at: str | None = None) -> NoReturn:
        raise self.error(path, message, at)

    def error(self, path: str, message: str, at: str | None = None) -> SpecError:
        """SpecError for the key `path`, located at `at` (default the key itself; e.g. a missing
        key at the key that asks for it): its YAML line, or its origin when overridden."""
        where = path if at is None else at
        origin = self.origin(where)
        if origin is not None:      # an overridden value has no YAML line: say where it came from
            return SpecError(self.source, f"{path} ({origin})", message)
        if self.overridden:
            message += f" (with {', '.join(sorted(set(self.overridden.values())))})"
        return SpecError(self.source, path, message, self.line(where))

    def origin(self, path: str) -> str | None:
        """Where the value at `path` (or at an overridden parent of it) came from, if overridden."""
        for over, origin in self.overridden.items():
            if path == over or path.startswith((over + ".", over + "[")):
                return origin
        return None

    def mapping(self, value: Any, path: str, required: tuple[str, ...],
                optional: tuple[str, ...]) -> dict[str, Any]:
        """A mapping with exactly the known keys: all required ones, no unknown ones."""
        if not isinstance(value, dict):
            self.fail(path, f"expected a mapping with keys {', '.join(required + optional)}, got {_kind(value)}")
        known = required + optional
        for key in value:
            if key not in known:
                close = difflib.get_close_matches(key, known, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                allowed = ", ".join(known)
                self.fail(_join(path, key), f"unknown key '{shorten(key)}'{hint}; allowed here: {allowed}")
        for key in required:
            if key not in value:
                self.fail(_join(path, key), "required key is missing")
        return value

    def sequence(self, value: Any, path: str, what: str, length: int | None = None) -> list[Any]:
        if not isinstance(value, list):
            self.fail(path, f"expected a list ({what}), got {_kind(value)}")
        if length is not None and len(value) != length:
            self.fail(path, f"expected {length} value{'s' * (length != 1)} ({what}), got {len(value)}")
        return value

    def scalar(self, value: Any, path: str, what: str) -> Scalar:
        if not isinstance(value, Scalar) or value.kind in ("null", "bool"):
            self.fail(path, f"expected {what}, got {_kind(value)}")
        return value

    def number(self, value: Any, path: str) -> sp.Rational:
        """An exact Rational from the scalar's text: 0.95, -2, 1e-3, 10/7."""
        text = self.scalar(value, path, "a number").text
        if _INF_NAN.fullmatch(text.strip()):
            self.fail(path, f"expected a finite number, got '{text}'")
        try:
            value = parse_number(text)
            self.values.append((path, value))
            return value
        except UnknownNameError:
            self.fail(path, f"expected a number such as 0.5, 2, 1e-3 or 10/7, got '{shorten(text)}'")
        except ExprError as exc:
            self.fail(path, f"expected a number such as 0.5, 2, 1e-3 or 10/7, got '{shorten(text)}' ({exc})")

    def positive(self, value: Any, path: str, what: str) -> sp.Rational:
        number = self.number(value, path)
        if number <= 0:
            self.fail(path, f"{what} must be > 0, got {value.text}")
        return number

    def numbers(self, value: Any, path: str, what: str, length: int) -> tuple[sp.Rational, ...]:
        items = self.sequence(value, path, what, length)
        return tuple(self.number(item, f"{path}[{k}]") for k, item in enumerate(items))

    def gains(self, value: Any, path: str, symbol: str, length: int) -> tuple[sp.Rational, ...]:
        """`length` positive numbers symbol_1..symbol_length (c, lambda)."""
        items = self.sequence(value, path, _indexed(symbol, length), length)
        return tuple(self.positive(item, f"{path}[{k}]", f"{symbol}_{k + 1}") for k, item in enumerate(items))

    def choice(self, value: Any, path: str, choices: tuple[str, ...]) -> str:
        text = self.scalar(value, path, f"one of {', '.join(choices)}").text
        if text not in choices:
            self.fail(path, f"expected one of {', '.join(choices)}, got '{shorten(text)}'")
        return text

    def option(self, section: dict[str, Any], key: str, path: str, choices: tuple[str, ...]) -> str:
        """An optional choice; the first of `choices` is the default."""
        return self.choice(section[key], path, choices) if key in section else choices[0]

    def expression(self, value: Any, path: str, field: _Field) -> sp.Expr:
        text = self.scalar(value, path, "an expression (a string or a number)").text
        names = {str(v): v for v in field.variables}
        try:
            expr = parse_expression(text, names, allow_step=field.allow_step)
            self.values.append((path, expr))
            return expr
        except UnknownNameError as exc:
            self.fail(path, field.unknown_name(exc.name))
        except ExprError as exc:
            self.fail(path, str(exc))

    def flag(self, section: dict[str, Any], key: str, path: str) -> bool:
        """An optional boolean (default false)."""
        if key not in section:
            return False
        value = section[key]
        if not isinstance(value, Scalar) or value.kind != "bool":
            self.fail(path, f"expected true or false, got {_kind(value)}")
        return value.text.strip().lower() in ("true", "yes", "on")


_EMPTY: list[Any] = []
_ZERO_TEXT = Scalar("0", TAG + "int")


# --- helpers ----------------------------------------------------------------------------

def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _kind(value: Any) -> str:
    """How a value reads in a message: 'a mapping', 'a list', "'abc'", 'nothing (null)'."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value.kind == "null":
        return "nothing (null)"
    if value.kind == "bool":
        return f"the boolean '{value.text}'"
    return f"'{shorten(value.text)}'"


def _show(expr: sp.Expr) -> str:
    return shorten(str(expr))


def _state_list(n: int) -> str:
    return ", ".join(str(x) for x in states(n))


def _indexed(symbol: str, count: int) -> str:
    """'c_1..c_3', 'lambda_1', or 'no rho_hat when n = 1' for count 0."""
    if count == 0:
        return f"no {symbol} when n = 1"
    return f"{symbol}_1" if count == 1 else f"{symbol}_1..{symbol}_{count}"

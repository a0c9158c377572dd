"""Real domains of spec expressions over a box (the operating region).

A spec expression is real and smooth everywhere except where one of its parts
leaves its domain:

    b**e, e not an integer constant      b > 0   (a non-integer or variable power)
    b**(-k), k > 0 an integer             b != 0  (a division)
    log(a)                                a > 0
    tan(a)                                cos(a) != 0

(sqrt(a) is a**(1/2) in sympy: b > 0, which also keeps its derivatives, which
the controller uses, finite.) `first_domain_problem` checks every such part,
innermost first, over a box of its variables: it either proves the condition
with interval arithmetic (mpmath.iv, outward rounded; each box whose enclosure
does not decide is bisected along its widest side, up to a budget), or finds a
point of the box where it fails (a witness), or reports that it could not
decide within the budget. Only a proof is accepted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mpmath
import sympy as sp

from fogen.core.functions import BY_SYMPY

__all__ = ["DomainProblem", "first_domain_problem", "sampled_range"]

BUDGET = 4000                  # boxes examined per condition
_IV = mpmath.iv
_NUMERIC = {cls: f.numeric for cls, f in BY_SYMPY.items()}


@dataclass(frozen=True)
class DomainProblem:
    part: sp.Expr                     # the sub-expression whose condition fails (the base, the log argument, ...)
    condition: str                    # "> 0" or "!= 0"
    what: str                         # "the base of a non-integer power", "the argument of log", ...
    witness: dict[sp.Symbol, float] | None   # a point of the box where it fails; None: not decided
    value: float | None = None        # the part's value at the witness

    def describe(self) -> str:
        """'the argument of log, x1 - 1, must be > 0 over the region, but it is -0.5 at x1 = 0.5'."""
        head = f"{self.what}, {_show(self.part)}, must be {self.condition} over the region"
        if self.witness is None:
            return f"{head}, which could not be shown (interval bisection undecided: shrink the region)"
        where = ", ".join(f"{s} = {v:.6g}" for s, v in sorted(self.witness.items(), key=lambda kv: kv[0].name))
        if self.condition == "!= 0":
            return f"{head}, but it vanishes at {where}"
        return f"{head}, but it is {self.value:.6g} at {where}"


class _Undecided(Exception):
    """An enclosure could not be computed on this box (e.g. a part outside its domain there)."""


def first_domain_problem(expr: sp.Expr, box: dict[sp.Symbol, tuple[float, float]]) -> DomainProblem | None:
    """The first part of `expr` (innermost first) whose domain condition does not hold on the
    whole box, or None when every condition is proven."""
    for part, condition, what in _conditions(expr):
        problem = _check(part, condition, what, box)
        if problem is not None:
            return problem
    return None


@lru_cache(maxsize=64)
def sampled_range(expr: sp.Expr, symbol: sp.Symbol, lo: float, hi: float, n: int = 2001) -> tuple[float, float]:
    """(min, max) of expr(symbol) over n equispaced points of [lo, hi] (where finite): a range
    for messages, not a bound. Kept per process (a spec read evaluates r(t) here twice, and a
    sweep reads the spec again for every case, with the same r)."""
    values = [v for k in range(n) if (v := _value(expr, {symbol: lo + (hi - lo) * k / (n - 1)})) is not None]
    return (min(values), max(values)) if values else (math.nan, math.nan)


def _conditions(expr: sp.Expr):
    """(part, condition, what) for every domain-restricted node, children before parents."""
    for node in sp.postorder_traversal(expr):
        if node.is_Pow and not node.base.is_number:
            exp = node.exp
            if not (exp.is_Integer or (exp.is_number and exp.is_integer)):
                yield node.base, "> 0", ("the base of a variable power" if not exp.is_number
                                         else "the base of a non-integer power")
            elif exp.is_negative:
                yield node.base, "!= 0", "the denominator"
        elif isinstance(node, sp.log) and not node.args[0].is_number:
            yield node.args[0], "> 0", "the argument of log"
        elif isinstance(node, sp.tan) and not node.args[0].is_number:
            yield sp.cos(node.args[0]), "!= 0", "the denominator of tan"


def _check(part, condition, what, box) -> DomainProblem | None:
    names = sorted(part.free_symbols & set(box), key=lambda s: s.name)
    if not names:
        return None
    sub = {s: box[s] for s in names}
    stack = [sub]
    examined = 0
    while stack:
        current = stack.pop()
        examined += 1
        try:
            if _holds(_enclose(part, current), condition):
                continue
        except _Undecided:
            pass
        witness = _witness(part, condition, current)
        if witness is not None:
            return DomainProblem(part, condition, what, *witness)
        if examined >= BUDGET:
            return DomainProblem(part, condition, what, None)
        widest = max(names, key=lambda s: (current[s][1] - current[s][0], s.name))
        lo, hi = current[widest]
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            return DomainProblem(part, condition, what, None)
        stack += [{**current, widest: (mid, hi)}, {**current, widest: (lo, mid)}]
    return None


def _holds(enc, condition: str) -> bool:
    lo, hi = enc
    return lo > 0 if condition == "> 0" else (lo > 0 or hi < 0)


def _witness(part, condition, box):
    """(point, value) where the condition fails among the box's centre and corners (for
    "!= 0" also: two of them of opposite sign, a zero lies between; the point is the first)."""
    names = sorted(box, key=lambda s: s.name)
    points = [{s: 0.5 * (box[s][0] + box[s][1]) for s in names}]
    if len(names) <= 6:
        for mask in range(2 ** len(names)):
            points.append({s: box[s][(mask >> k) & 1] for k, s in enumerate(names)})
    values = []
    for point in points:
        value = _value(part, point)
        if value is None:
            continue
        if (condition == "> 0" and value <= 0) or (condition == "!= 0" and value == 0):
            return point, value
        values.append((point, value))
    if condition == "!= 0":
        positive = [pv for pv in values if pv[1] > 0]
        negative = [pv for pv in values if pv[1] < 0]
        if positive and negative:
            return _zero_between(part, negative[0][0], positive[0][0])
    return None


def _zero_between(part, neg, pos):
    """(point, value) near a zero of the continuous `part` on the segment from a point where
    it is negative to one where it is positive (bisection)."""
    a, b = 0.0, 1.0
    for _ in range(60):
        m = 0.5 * (a + b)
        value = _value(part, {s: neg[s] + m * (pos[s] - neg[s]) for s in neg})
        if value is None or value == 0:
            break
        a, b = (m, b) if value < 0 else (a, m)
    m = 0.5 * (a + b)
    point = {s: neg[s] + m * (pos[s] - neg[s]) for s in neg}
    return point, _value(part, point)


def _value(expr, point) -> float | None:
    """The expression at a point in double precision, None where it is not a finite real."""
    try:
        value = _eval(expr, point)
    except (ValueError, OverflowError, ZeroDivisionError, TypeError):
        return None
    return value if math.isfinite(value) else None


def _eval(node, point) -> float:
    if node.is_Symbol:
        return float(point[node])
    if node.is_Rational:
        return node.p / node.q
    if node.is_number and node.is_Atom:
        return float(node)
    args = [_eval(a, point) for a in node.args]
    if node.is_Add:
        return math.fsum(args)
    if node.is_Mul:
        return math.prod(args)
    if node.is_Pow:
        return math.pow(*args)
    if type(node) in _NUMERIC:
        return _NUMERIC[type(node)](*args)
    if isinstance(node, sp.Heaviside):
        return 1.0 if args[0] >= 0 else 0.0
    raise ValueError(f"cannot evaluate {type(node).__name__}")


# -- interval enclosures ----------------------------------------------------------------

def _enclose(expr, box) -> tuple[float, float]:
    """An outward-rounded enclosure (lo, hi) of expr over the box; _Undecided where a part
    leaves its domain on the box (the caller bisects)."""
    iv = _iv(expr, box)
    lo, hi = float(iv.a), float(iv.b)
    if math.isnan(lo) or math.isnan(hi):
        raise _Undecided
    return lo, hi


def _iv(node, box):
    if node.is_Symbol:
        if node not in box:
            raise _Undecided
        lo, hi = box[node]
        return _IV.mpf([lo, hi])
    if node.is_Rational:
        return _IV.mpf(node.p) / node.q
    if node.is_number:
        value = float(node)
        return _IV.mpf([math.nextafter(value, -math.inf), math.nextafter(value, math.inf)])
    args = [_iv(a, box) for a in node.args]
    try:
        if node.is_Add:
            out = args[0]
            for a in args[1:]:
                out = out + a
            return out
        if node.is_Mul:
            out = args[0]
            for a in args[1:]:
                out = out * a
            return out
        if node.is_Pow:
            return _pow(node, *args)
        return _function(node, args[0])
    except (mpmath.libmp.ComplexResult, ZeroDivisionError, ValueError):
        raise _Undecided from None


def _pow(node, base, exp):
    if node.exp.is_Integer:
        k = int(node.exp)
        if k < 0 and base.a <= 0 <= base.b:
            raise _Undecided
        return base ** k
    if not base.a > 0:
        raise _Undecided
    return _IV.exp(exp * _IV.log(base))


def _function(node, a):
    if isinstance(node, sp.exp):
        return _IV.exp(a)
    if isinstance(node, sp.log):
        if not a.a > 0:
            raise _Undecided
        return _IV.log(a)
    if isinstance(node, sp.sin):
        return _IV.sin(a)
    if isinstance(node, sp.cos):
        return _IV.cos(a)
    if isinstance(node, sp.tan):
        c = _IV.cos(a)
        if c.a <= 0 <= c.b:
            raise _Undecided
        return _IV.sin(a) / c
    if isinstance(node, sp.sinh):
        return (_IV.exp(a) - _IV.exp(-a)) / 2
    if isinstance(node, sp.cosh):
        return (_IV.exp(a) + _IV.exp(-a)) / 2
    if isinstance(node, (sp.tanh, sp.atan)):          # increasing: the ends, widened
        f = mpmath.tanh if isinstance(node, sp.tanh) else mpmath.atan
        return _IV.mpf([_down(f(a.a)), _up(f(a.b))])
    if isinstance(node, sp.Heaviside):
        return _IV.mpf([0, 1])
    raise _Undecided


def _down(v) -> float:
    return math.nextafter(float(v), -math.inf)


def _up(v) -> float:
    return math.nextafter(float(v), math.inf)


def _show(expr: sp.Expr) -> str:
    text = str(expr)
    return text if len(text) <= 60 else text[:57] + "..."

"""The shared vocabulary of the design: the robust term, the design options
as enums, 1-based sequences in the paper's indexing, and the labels that say
what each derived symbol is.

Later stages (code generation, checks, printing) import from here, never
from derive.py, so they do not depend on how the design is derived.
"""

from __future__ import annotations

import enum
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Generic, TypeVar

import mpmath
import sympy as sp

if TYPE_CHECKING:
    import casadi as ca


class SmoothSign(sp.Function):
    """sg(z, eps) = z / sqrt(z^2 + eps^2), Lemma 6 (eq:eqL2_2).

    One definition for every stage: the sympy form and derivatives (the
    derivation), the CasADi form (the C), the mpmath form (fogen verify).
    In C and in the high-precision reference eps is floored at the
    precision's smallest normal number, so sg(0, 0) = 0 once exp(-a t)
    underflows (docs/method.md#epsilon-underflow)."""

    nargs = 2

    @classmethod
    def eval(cls, z, eps):
        if z.is_zero:
            return sp.Integer(0)
        return None

    def fdiff(self, argindex=1):
        z, eps = self.args
        den = (z**2 + eps**2) ** sp.Rational(3, 2)
        return eps**2 / den if argindex == 1 else -z * eps / den

    def as_explicit(self) -> sp.Expr:
        z, eps = self.args
        return z / sp.sqrt(z**2 + eps**2)

    def _eval_evalf(self, prec):
        return self.as_explicit()._eval_evalf(prec)

    def _latex(self, printer):
        z, eps = (printer._print(a) for a in self.args)
        return rf"\operatorname{{sg}}\left({z}, {eps}\right)"

    def _sympystr(self, printer):
        return "sg(%s, %s)" % tuple(printer._print(a) for a in self.args)

    @staticmethod
    def casadi(z: ca.SX, eps: ca.SX, floor: float) -> ca.SX:
        """z / hypot(z, max(eps, floor)): no overflow in z^2, 0 at z = 0 for any eps >= 0."""
        import casadi as ca          # on first use: a cached build never needs it

        return z / ca.hypot(z, ca.fmax(eps, floor))

    @staticmethod
    def mp(z, eps, floor: float = 0.0):
        e = max(eps, mpmath.mpf(floor))
        return z / mpmath.sqrt(z * z + e * e) if z != 0 else mpmath.mpf(0)


class RobustTerm(enum.StrEnum):
    """s(z_n), the term that compensates the disturbance bound in u and in the D_hat law."""

    SG = "sg"            # the paper: sg(z_n, eps(t))
    SIGN = "sign"        # robust-term variant sign(z_n)
    ATAN10 = "atan10"    # robust-term variant arctan(10 z_n)

    def expression(self, z: sp.Expr, eps: sp.Expr) -> sp.Expr:
        if self is RobustTerm.SG:
            return SmoothSign(z, eps)
        if self is RobustTerm.SIGN:
            return sp.sign(z)
        return sp.atan(10 * z)


class ChainRule(enum.StrEnum):
    """Which terms zeta_i subtracts (docs/method.md#which-partials)."""

    PAPER = "paper"          # eq:eqzder_vars to the letter
    EXTENDED = "extended"    # also (d alpha/d rho_hat) D^a rho_hat and (d alpha/d r) D^a r


T = TypeVar("T")


class OneBased(Sequence, Generic[T]):
    """A read-only sequence indexed as in the paper: items first..last.

    `seq[i]` is the i-th quantity (z[1] is z_1, zeta[2] is zeta_2); an index
    outside first..last raises IndexError instead of silently shifting.
    Iteration and len() see the values in order."""

    __slots__ = ("first", "_items")

    def __init__(self, items, first: int = 1):
        self.first = first
        self._items = tuple(items)

    def __getitem__(self, i):
        if isinstance(i, slice):
            raise TypeError("OneBased does not slice: iterate or index i in first..last")
        k = i - self.first
        if not 0 <= k < len(self._items):
            raise IndexError(f"index {i} outside {self.first}..{self.last}")
        return self._items[k]

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[T]:
        return iter(self._items)

    def __eq__(self, other) -> bool:
        if isinstance(other, OneBased):
            return self.first == other.first and self._items == other._items
        return tuple(self._items) == tuple(other) if isinstance(other, (tuple, list)) else NotImplemented

    def __hash__(self) -> int:
        return hash((self.first, self._items))

    def __repr__(self) -> str:
        return f"OneBased({list(self._items)!r}, first={self.first})"

    @property
    def last(self) -> int:
        return self.first + len(self._items) - 1

    def indices(self) -> range:
        return range(self.first, self.first + len(self._items))

    def items(self):
        return zip(self.indices(), self._items)


@dataclass(frozen=True)
class Label:
    """What a symbol of the design is, so printers and callers never parse names.

    `text` is the plain form (z2, dalpha1/dx1), `latex` the LaTeX one, `kind`
    the role (input, eps, z, alpha, phi_v, zeta, law, robust, u, partial) and
    `index` the paper's indices (i for z_i; (i, k) for an entry of phi_{v,i}).
    A partial derivative records the innermost differentiated quantity `of`
    and the variables `wrt` (outermost last)."""

    text: str
    latex: str
    kind: str = "input"
    index: tuple[int, ...] = ()
    of: Label | None = None
    wrt: tuple[Label, ...] = ()

    @property
    def order(self) -> int:
        return len(self.wrt)

    def partial(self, var: Label) -> Label:
        """The label of d(self)/d(var)."""
        inner, wrt = (self.of, self.wrt) if self.kind == "partial" else (self, ())
        wrt = (*wrt, var)
        order = len(wrt)
        sup = "" if order == 1 else f"^{{{order}}}"
        den = " ".join(r"\partial " + v.latex for v in wrt)
        text = f"d{'' if order == 1 else order}{inner.text}/" + "".join(f"d{v.text}" for v in wrt)
        return Label(text=text, latex=rf"\frac{{\partial{sup} {inner.latex}}}{{{den}}}", kind="partial",
                     index=inner.index, of=inner, wrt=wrt)

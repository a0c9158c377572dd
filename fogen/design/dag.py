"""A sympy expression DAG: named intermediates plus memoised total derivatives.

Backstepping differentiates alpha_{i-1}, which contains partials of
alpha_{i-2}, which contain partials of alpha_{i-3}, ... Written out as one
sympy tree, alpha_{n-1} grows exponentially with n. Here every quantity of
the design (z_i, alpha_i, a law, a partial) is a *named intermediate*: a
symbol whose definition refers to base variables and earlier intermediates.
Total derivatives are taken through the chain rule

    d w / d b = sum_s (partial def(w) / partial s) * (d s / d b),

each one memoised as a new intermediate, and skipped when b is not among
the base variables w depends on. Partials commute, so a mixed partial is one
intermediate whatever the order it is asked for in (d(dw/da)/db is the
d(dw/db)/da computed first). alpha_{n-1} still holds partials of alpha_1 of
order n - 2 in every mix of the variables, so the DAG grows about 4x per
order (docs/benchmarks.md, codegen), far slower than the trees; CasADi
receives it as a graph (see emit.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp
from sympy import S
from sympy.core.add import _addsort
from sympy.core.mul import _mulsort

from fogen.design.vocabulary import Label


# Fast paths for the product rule's monomials and their sums: the very expressions sp.Mul and
# sp.Add return (sympy's canonical order, from its own sort keys), without their general flatten.

def _monomial_factors(e: sp.Expr) -> frozenset | None:
    """The symbols of a product of distinct symbols (times a rational first), else None."""
    args = e.args if e.is_Mul else (e,)
    syms = args[1:] if args[0].is_Rational else args
    if not all(a.is_Symbol for a in syms):
        return None
    out = frozenset(syms)
    return out if len(out) == len(syms) else None


def _sum(terms: list[sp.Expr]) -> sp.Expr:
    """sp.Add(*terms); directly when the terms are rationals and monomials of distinct symbol sets."""
    coeff = S.Zero
    seen: set[frozenset] = set()
    out = []
    for t in terms:
        if t.is_Rational:
            coeff += t
            continue
        key = _monomial_factors(t) if (t.is_Symbol or t.is_Mul) else None
        if key is None or key in seen:
            return sp.Add(*terms)
        seen.add(key)
        out.append(t)
    _addsort(out)
    if coeff is not S.Zero:
        out.insert(0, coeff)
    return sp.Add._from_args(out)


def _monomial(args: tuple, k: int, df: sp.Expr) -> sp.Expr:
    """sp.Mul(*args[:k], df, *args[k+1:]) for the canonical args of a product of distinct
    symbols (times a rational first) and a rational or new symbol df, without sympy's
    general flatten: the same expression (sympy's own factor order)."""
    coeff = args[0] if (args[0].is_Rational and k != 0) else S.One
    syms = [a for j, a in enumerate(args) if j != k and a.is_Symbol]
    if df.is_Rational:
        coeff = coeff * df
    else:
        syms.append(df)
        _mulsort(syms)
    if coeff == 1:
        return syms[0] if len(syms) == 1 else (sp.Mul._from_args(syms) if syms else coeff)
    return sp.Mul._from_args([coeff, *syms]) if syms else coeff


@dataclass
class ExprDAG:
    base: frozenset[sp.Symbol]
    defs: dict[sp.Symbol, sp.Expr] = field(default_factory=dict)   # insertion order = topological order
    deps: dict[sp.Symbol, frozenset[sp.Symbol]] = field(default_factory=dict)
    labels: dict[sp.Symbol, Label] = field(default_factory=dict)   # what each symbol is (base and defined)
    # partials keyed by (root intermediate, the sorted names of the variables): mixed partials
    # commute, so d(dw/da)/db and d(dw/db)/da are one intermediate (the first one asked for)
    _derivs: dict[tuple[sp.Symbol, tuple[str, ...]], sp.Expr] = field(default_factory=dict)
    _partial_of: dict[sp.Symbol, tuple[sp.Symbol, tuple[str, ...]]] = field(default_factory=dict)
    _dep_cache: dict[sp.Expr, frozenset[sp.Symbol]] = field(default_factory=dict)
    _uses_cache: dict[sp.Symbol, tuple[sp.Symbol, ...]] = field(default_factory=dict)

    def define(self, name: str, expr: sp.Expr, label: Label | None = None) -> sp.Expr:
        """Name `expr`; trivial expressions (numbers, single symbols) stay as they are.
        `label` says what the quantity is (default: its name, outside any step)."""
        expr = sp.sympify(expr)
        if expr.is_Atom:
            return expr
        sym = sp.Symbol(name, real=True)
        if sym in self.defs or sym in self.base:
            raise ValueError(f"intermediate {name!r} defined twice")
        self.defs[sym] = expr
        self.deps[sym] = self.base_dependencies(expr)
        self.labels[sym] = label or Label(name, name)
        return sym

    def label(self, s: sp.Symbol) -> Label:
        return self.labels.get(s) or Label(s.name, s.name)

    def base_dependencies(self, expr: sp.Expr) -> frozenset[sp.Symbol]:
        out: set[sp.Symbol] = set()
        for s in expr.free_symbols:
            out |= self.deps[s] if s in self.defs else ({s} if s in self.base else set())
        return frozenset(out)

    def diff(self, expr: sp.Expr, var: sp.Symbol) -> sp.Expr:
        """Total derivative of `expr` with respect to the base variable `var`."""
        if var not in self.base:
            raise ValueError(f"{var} is not a base variable")
        return self._diff(sp.sympify(expr), var)

    def _diff(self, e: sp.Expr, var: sp.Symbol) -> sp.Expr:
        # Structural recursion that prunes every subtree not depending on var:
        # far cheaper than sympy's generic Derivative machinery on large sums.
        if e.is_Symbol:
            return self._total(e, var)
        if e.is_Atom or var not in self._sub_deps(e):
            return sp.Integer(0)
        if e.is_Add:
            return _sum([self._diff(a, var) for a in e.args])
        if e.is_Mul:
            args = e.args
            factors = _monomial_factors(e)
            terms = []
            for k, f in enumerate(args):
                df = self._diff(f, var)
                if df is S.Zero or (df.is_Number and df == 0):
                    continue
                if factors is not None and (df.is_Rational or (df.is_Symbol and df not in factors)):
                    terms.append(_monomial(args, k, df))
                else:
                    terms.append(sp.Mul(*args[:k], df, *args[k + 1:]))
            return _sum(terms)
        if e.is_Pow:
            b, p = e.args
            db = self._diff(b, var)
            if var not in self._sub_deps(p):
                return p * b ** (p - 1) * db
            # b^p = exp(p log b): d(b^p) = b^p (p' log b + p b'/b)
            return e * (self._diff(p, var) * sp.log(b) + p * db / b)
        # the non-smooth functions of the deployable modifications: derivatives almost everywhere
        # (|a|' = sign(a) a'; sign, U: 0 off their jump), never the complex-argument forms of sympy
        if isinstance(e, sp.Abs):
            return sp.sign(e.args[0]) * self._diff(e.args[0], var)
        if isinstance(e, (sp.sign, sp.Heaviside)):
            return sp.Integer(0)
        # any other function f(a_1, ..., a_k): chain rule through each argument POSITION
        # (two equal arguments are two terms: xreplace of the value would merge them)
        terms = []
        dummies = [sp.Dummy() for _ in e.args]
        for k, arg in enumerate(e.args):
            da = self._diff(arg, var)
            if da != 0:
                outer = e.func(*dummies)
                back = dict(zip(dummies, e.args))
                terms.append(sp.diff(outer, dummies[k]).xreplace(back) * da)
        return sp.Add(*terms)

    def _sub_deps(self, e: sp.Expr) -> frozenset[sp.Symbol]:
        hit = self._dep_cache.get(e)
        if hit is None:
            hit = self.base_dependencies(e)
            self._dep_cache[e] = hit
        return hit

    def _total(self, s: sp.Symbol, var: sp.Symbol) -> sp.Expr:
        if s not in self.defs:
            return sp.Integer(1) if s == var else sp.Integer(0)
        if var not in self.deps[s]:
            return sp.Integer(0)
        root, wrt = self._partial_of.get(s, (s, ()))
        key = (root, tuple(sorted((*wrt, var.name))))
        hit = self._derivs.get(key)
        if hit is None:
            name = f"d{s.name}__d{var.name}"
            hit = self.define(name, self._diff(self.defs[s], var), self.label(s).partial(self.label(var)))
            if hit.is_Symbol and hit.name == name:      # a new intermediate (not a number or an alias)
                self._partial_of[hit] = key
            self._derivs[key] = hit
        return hit

    def expand(self, expr: sp.Expr) -> sp.Expr:
        """Substitute every intermediate: the tree form (only for small checks)."""
        cache: dict[sp.Symbol, sp.Expr] = {}
        for s, d in self.defs.items():
            cache[s] = d.xreplace(cache)
        return sp.sympify(expr).xreplace(cache)

    def needed(self, exprs) -> list[sp.Symbol]:
        """Intermediates that `exprs` depend on, in topological order."""
        todo = [s for e in exprs for s in sp.sympify(e).free_symbols if s in self.defs]
        seen: set[sp.Symbol] = set()
        while todo:
            s = todo.pop()
            if s in seen:
                continue
            seen.add(s)
            todo.extend(t for t in self._uses(s) if t not in seen)
        return [s for s in self.defs if s in seen]

    def _uses(self, s: sp.Symbol) -> tuple[sp.Symbol, ...]:
        """The intermediates the definition of `s` refers to (memoised: a definition never changes)."""
        hit = self._uses_cache.get(s)
        if hit is None:
            hit = self._uses_cache[s] = tuple(t for t in self.defs[s].free_symbols if t in self.defs)
        return hit

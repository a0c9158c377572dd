"""The expression DAG: total derivatives through named intermediates."""

import random

import sympy as sp

from fogen.design.dag import ExprDAG

x, y, w = sp.symbols("x y w", real=True)


def test_trivial_expressions_are_not_named():
    dag = ExprDAG(frozenset([x]))
    assert dag.define("a", x) is x
    assert dag.define("b", sp.Integer(3)) == 3
    assert not dag.defs


def test_diff_matches_sympy_on_the_expanded_tree():
    dag = ExprDAG(frozenset([x, y, w]))
    a = dag.define("a", sp.sin(x) * y + x**3 / (1 + y**2))
    b = dag.define("b", a**2 * sp.exp(-w) + sp.sqrt(1 + a**2) * x)
    c = dag.define("c", sp.atan(b * a) - sp.tanh(y) * b / a)
    for var in (x, y, w):
        for expr in (a, b, c, dag.diff(c, x)):
            got = sp.lambdify((x, y, w), dag.expand(dag.diff(expr, var)), "mpmath")
            ref = sp.lambdify((x, y, w), sp.diff(dag.expand(expr), var), "mpmath")
            for _ in range(3):
                pt = [random.uniform(0.2, 2.0) for _ in range(3)]
                assert abs(got(*pt) - ref(*pt)) <= 1e-12 * max(1.0, abs(ref(*pt)))


def test_derivatives_are_memoised_and_pruned():
    dag = ExprDAG(frozenset([x, y]))
    a = dag.define("a", x**2)
    assert dag.diff(a, y) == 0                      # a does not depend on y: nothing defined
    first = dag.diff(a, x)
    n_defs = len(dag.defs)
    assert dag.diff(a, x) == first and len(dag.defs) == n_defs
    assert sp.Symbol("da__dx", real=True) in dag.defs


def test_needed_is_topological():
    dag = ExprDAG(frozenset([x]))
    a = dag.define("a", sp.sin(x))
    b = dag.define("b", a + x**2)
    dag.define("unused", sp.cos(x))
    c = dag.define("c", a * b)
    assert dag.needed([c]) == [a, b, c]


def test_a_mixed_partial_is_one_intermediate_in_either_order():
    dag = ExprDAG(frozenset([x, y, w]))
    a = dag.define("a", sp.sin(x * y) * sp.exp(w) + x**3 * y**2)
    first = dag.diff(dag.diff(dag.diff(a, x), y), w)
    for order in ((y, x, w), (w, y, x), (x, w, y), (y, w, x), (w, x, y)):
        e = a
        for var in order:
            e = dag.diff(e, var)
        assert e == first
    assert dag.diff(dag.diff(a, y), x) == dag.diff(dag.diff(a, x), y)
    # a and one partial per nonempty subset of {x, y, w}, not one per order of differentiation
    assert len(dag.defs) == 1 + 7
    ref = sp.diff(dag.expand(a), x, y, w)
    got = dag.expand(first)
    for _ in range(3):
        pt = {s: random.uniform(0.2, 2.0) for s in (x, y, w)}
        assert abs(float(got.subs(pt)) - float(ref.subs(pt))) <= 1e-12 * max(1.0, abs(float(ref.subs(pt))))


_SYMS = sp.symbols("a b c d e", real=True) + sp.symbols("p q")   # two assumption sets: sympy orders both
_RATIONALS = (sp.Integer(1), sp.Integer(-1), sp.Integer(2), sp.Rational(-3, 7), sp.Integer(0))


def _random_monomial(rng):
    syms = rng.sample(_SYMS, rng.randint(1, 3))
    return sp.Mul(rng.choice(_RATIONALS[:4]), *syms)


def test_the_product_rule_fast_paths_build_what_sympy_builds():
    """_monomial and _sum skip sympy's general flatten: the expressions must be sympy's own
    (same args in the same order: equal srepr), including the cases they hand back to sympy."""
    from fogen.design.dag import _monomial, _monomial_factors, _sum
    rng = random.Random(7)
    for _ in range(400):
        e = _random_monomial(rng)
        factors = _monomial_factors(e)
        if factors is None or not e.is_Mul:
            continue
        for k in range(len(e.args)):
            df = rng.choice([*_RATIONALS[:4], *(s for s in _SYMS if s not in factors)])
            got = _monomial(e.args, k, df)
            assert sp.srepr(got) == sp.srepr(sp.Mul(*e.args[:k], df, *e.args[k + 1:]))
        terms = [_random_monomial(rng) for _ in range(rng.randint(0, 5))]
        terms += rng.sample([*_RATIONALS, sp.sin(_SYMS[0]), _SYMS[1] ** 2], rng.randint(0, 2))
        rng.shuffle(terms)
        assert sp.srepr(_sum(terms)) == sp.srepr(sp.Add(*terms))

"""Property: the DAG's total derivatives equal sympy's derivative of the expanded tree.

Random expressions of x1..x3 over every operator and function of the spec
whitelist (fogen.core.functions.SPEC_FUNCTIONS; + - * / **, constant and
variable exponents) and the robust term sg(z, eps) (two arguments, possibly
equal), with random nested intermediates named through ExprDAG.define, are
differentiated by ExprDAG.diff and, independently, by sympy.diff of the fully
expanded tree (sg written out as z/sqrt(z^2 + eps^2), so its fdiff is checked
too). Both are evaluated in 60-digit arithmetic at random points where both are
finite, real and stable (the same in 60 and 400 digits); they must agree to
1e-25 relative. A second test shows the property is not vacuous: hypothesis
finds a counterexample for the DAG as it was before the lead's fix.
"""

from __future__ import annotations

import mpmath
import pytest
import sympy as sp
from hypothesis import HealthCheck, Phase, find, given, settings
from hypothesis import strategies as st

from fogen.core.functions import SPEC_FUNCTIONS
from fogen.core.symbols import states
from fogen.design.dag import ExprDAG
from fogen.design.vocabulary import SmoothSign

X = states(3)
FUNCTIONS = tuple(SPEC_FUNCTIONS)                      # every spec function
CONST_EXPONENTS = (2, 3, -1, -2, sp.Rational(1, 2), sp.Rational(-1, 2), sp.Rational(3, 2), sp.Rational(1, 3))
DIGITS = 60
STABLE_DIGITS = 400
REL_TOL = mpmath.mpf("1e-25")

leaf = st.one_of(
    st.tuples(st.just("var"), st.integers(0, 2)),
    st.tuples(st.just("const"), st.fractions(min_value=-3, max_value=3, max_denominator=7)),
)


def _extend(children):
    return st.one_of(
        st.tuples(st.sampled_from(("add", "sub", "mul", "div")), children, children),
        st.tuples(st.just("pow"), children, st.sampled_from(CONST_EXPONENTS)),
        st.tuples(st.just("vpow"), children, children),          # variable exponent b**p
        st.tuples(st.just("fn"), st.sampled_from(FUNCTIONS), children),
        st.tuples(st.just("sg"), children, children),
        st.tuples(st.just("sg_same"), children),                  # sg(a, a): equal arguments
        st.tuples(st.just("define"), children),                   # a named intermediate
    )


plans = st.recursive(leaf, _extend, max_leaves=10)


class _Builder:
    """Turns a plan into a sympy expression over the DAG, naming intermediates."""

    def __init__(self, dag_class=ExprDAG):
        self.dag = dag_class(frozenset(X))
        self.count = 0

    def __call__(self, plan) -> sp.Expr:
        kind = plan[0]
        if kind == "var":
            return X[plan[1]]
        if kind == "const":
            return sp.Rational(plan[1].numerator, plan[1].denominator)
        if kind in ("add", "sub", "mul", "div"):
            a, b = self(plan[1]), self(plan[2])
            return {"add": a + b, "sub": a - b, "mul": a * b, "div": a / b if b != 0 else a}[kind]
        if kind == "pow":
            return self(plan[1]) ** plan[2]
        if kind == "vpow":
            return self(plan[1]) ** self(plan[2])
        if kind == "fn":
            return SPEC_FUNCTIONS[plan[1]].sympy(self(plan[2]))
        if kind == "sg":
            return SmoothSign(self(plan[1]), self(plan[2]))
        if kind == "sg_same":
            a = self(plan[1])
            return SmoothSign(a, a)
        if kind == "define":
            self.count += 1
            return self.dag.define(f"w{self.count}", self(plan[1]))
        raise AssertionError(kind)


def _explicit(expr: sp.Expr) -> sp.Expr:
    return expr.replace(SmoothSign, lambda z, eps: z / sp.sqrt(z**2 + eps**2))


def _value(f, point):
    """f at point; None where it is not finite and real, or not stable: the values in
    DIGITS and in STABLE_DIGITS digits disagree (cancellation beyond DIGITS, e.g.
    1 + 1/|x| - 1/x at x = 1e-40). The STABLE_DIGITS value is returned."""
    values = []
    for digits in (DIGITS, STABLE_DIGITS):
        with mpmath.workdps(digits):
            try:
                v = mpmath.mpmathify(f(*[mpmath.mpf(c) for c in point]))
            except (ZeroDivisionError, ValueError, OverflowError, TypeError, ArithmeticError):
                return None
            if isinstance(v, mpmath.mpc):
                if abs(v.imag) > mpmath.mpf(10) ** (-DIGITS // 2) * max(1, abs(v.real)):
                    return None
                v = v.real
            if not mpmath.isfinite(v):
                return None
            values.append(v)
    with mpmath.workdps(STABLE_DIGITS):
        if abs(values[0] - values[1]) > mpmath.mpf(10) ** (-DIGITS + 10) * max(1, abs(values[1])):
            return None
    return values[1]


def _mismatch(plan, var, points, dag_class=ExprDAG) -> str | None:
    """A description of the first point where DAG and sympy derivatives differ, else None."""
    build = _Builder(dag_class)
    expr = build(plan)
    if not isinstance(expr, sp.Expr) or expr.has(sp.zoo, sp.nan, sp.oo, -sp.oo, sp.I):
        return None
    if expr.has(sp.Abs, sp.sign):   # sympy made (x**2)**p into |x|**(2p): not whitelisted (the parser rejects it)
        return None
    top = build.dag.define("top", expr)          # atoms (numbers, symbols) stay as they are
    x = X[var]
    by_dag = _explicit(build.dag.expand(build.dag.diff(top, x)))
    by_sympy = sp.diff(_explicit(build.dag.expand(top)), x)
    try:
        f_ref = sp.lambdify(X, by_sympy, "mpmath")
    except Exception:           # sympy's own result not printable: no reference here
        return None
    try:
        f_dag = sp.lambdify(X, by_dag, "mpmath")
    except Exception as exc:    # e.g. an unevaluated Derivative/Subs: not a derivative at all
        return f"d/d{x} of {build.dag.expand(top)}: the DAG gives {by_dag} ({type(exc).__name__})"
    for point in points:
        got, ref = _value(f_dag, point), _value(f_ref, point)
        if got is None or ref is None:
            continue
        with mpmath.workdps(STABLE_DIGITS):
            if not abs(got - ref) <= REL_TOL * max(1, abs(got), abs(ref)):
                return f"d/d{x} of {build.dag.expand(top)} at {point}: DAG {got}, sympy {ref}"
    return None


# coordinates 0 or of magnitude >= 1e-30: a smaller one needs more than STABLE_DIGITS digits
# wherever 1/x-sized terms cancel
coordinate = st.floats(-2.5, 2.5, allow_nan=False).map(lambda v: 0.0 if abs(v) < 1e-30 else v)
points_strategy = st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=4, max_size=4)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(plan=plans, var=st.integers(0, 2), points=points_strategy)
def test_dag_diff_equals_sympy_diff_of_the_expanded_tree(plan, var, points):
    problem = _mismatch(plan, var, points)
    assert problem is None, problem


class _OldDAG(ExprDAG):
    """The DAG before the lead's fix: a variable exponent went through the generic
    chain rule, which replaced each argument by value (x1**x1: both at once)."""

    def _diff(self, e, var):
        if e.is_Pow and var in self._sub_deps(e.exp) or (e.is_Function and not e.is_Atom):
            terms = []
            for arg in e.args:
                da = self._diff(arg, var)
                if da != 0:
                    dummy = sp.Dummy()
                    terms.append(sp.diff(e.xreplace({arg: dummy}), dummy).xreplace({dummy: arg}) * da)
            return sp.Add(*terms)
        return super()._diff(e, var)


def test_the_property_catches_the_old_chain_rule_bug():
    """The property is not vacuous: hypothesis finds a counterexample for the old DAG."""
    counterexample = find(
        st.tuples(plans, st.integers(0, 2), points_strategy),
        lambda case: _mismatch(*case, dag_class=_OldDAG) is not None,
        settings=settings(max_examples=1000, deadline=None, database=None, phases=[Phase.generate],
                          suppress_health_check=list(HealthCheck)))
    assert _mismatch(*counterexample) is None          # the current DAG gets it right


@pytest.mark.parametrize("text", ["x1**x2", "(1 + x1**2)**sin(x2)", "x2**(x1*x3)", "exp(x1)**x1"])
def test_variable_exponent_regression(text):
    """The class of bug the lead fixed (b**p with a variable exponent differentiated as
    p b**(p-1) b'): checked on named intermediates, in both positions."""
    from fogen.frontend.expr import parse_expression

    expr = parse_expression(text, {str(v): v for v in X})
    dag = ExprDAG(frozenset(X))
    inner = dag.define("inner", expr)
    outer = dag.define("outer", sp.sin(inner) * inner ** X[0])
    for x in X:
        got = sp.lambdify(X, dag.expand(dag.diff(outer, x)), "mpmath")
        ref = sp.lambdify(X, sp.diff(dag.expand(outer), x), "mpmath")
        with mpmath.workdps(DIGITS):
            for pt in ([0.7, 1.3, 0.4], [1.9, 0.2, 1.1]):
                pt = [mpmath.mpf(v) for v in pt]
                assert abs(got(*pt) - ref(*pt)) <= REL_TOL * max(1, abs(ref(*pt)))

"""Implicit product-trapezoidal corrector (Newton): exact solution, agreement
with the explicit full-memory scheme, stability beyond the explicit limit,
the corrector equation itself."""

import math

import numpy as np
import pytest

from fogen.fractional.caputo import mittag_leffler
from fogen.fractional.fixed_memory import design_scheme
from fogen.fractional.implicit import ImplicitFixedMemoryIntegrator, ImplicitFixedMemoryTrapezoid, NewtonStall
from fogen.fractional.product_integration import FullMemoryPECE
from fogen.fractional.stability import grows, pece_limit_closed_form
from support.helpers import nonlinear_jacobian, nonlinear_rhs


def linear(lam):
    return (lambda t, y: -lam * y), (lambda t, y: np.array([[-lam]]))


@pytest.mark.parametrize("alpha", [0.5, 0.95])
@pytest.mark.parametrize("graded", [True, False])
def test_order_on_mittag_leffler(alpha, graded):
    """D^a y = -y, y = E_a(-t^a): error at t = 2 falls like h^(1+a) (the t^a term of
    the solution limits the product trapezoid to 1 + a on a uniform grid)."""
    F, J = linear(1.0)
    errs = []
    for n in (40, 80, 160, 320):
        s = design_scheme(alpha, 1.0 / n, 2.0)
        sol = ImplicitFixedMemoryTrapezoid(s, graded).solve(F, 1.0, 2 * n, jacobian=J)
        assert math.isclose(sol.t[-1], 2.0)
        errs.append(abs(sol.y[-1, 0] - float(mittag_leffler(-(2.0 ** alpha), alpha, 1.0))))
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(order - (1.0 + alpha)) <= 0.1), order


@pytest.mark.parametrize("alpha", [0.6, 0.95])
def test_agrees_with_explicit_full_memory(alpha):
    """Both schemes converge to the same solution; they differ by the predictor defect."""
    diffs = []
    for n in (25, 50, 100, 200):
        h = 1.0 / n
        s = design_scheme(alpha, h, 4.0)
        tau = np.array(s.startup(True).tau)
        sol = ImplicitFixedMemoryTrapezoid(s).solve(nonlinear_rhs, [0.5, -0.5], 4 * n, jacobian=nonlinear_jacobian)
        ref = FullMemoryPECE(alpha, h, tau=tau).solve(nonlinear_rhs, [0.5, -0.5], 4 * n)
        assert np.allclose(sol.t, ref.t, rtol=1e-14, atol=0.0)
        diffs.append(np.max(np.abs(sol.y - ref.y)))
    order = np.log2(np.array(diffs[:-1]) / np.array(diffs[1:]))
    assert diffs[-1] < 1e-4
    assert np.all(order >= 1.0 + alpha - 0.15), order


@pytest.mark.parametrize("alpha", [0.5, 0.95])
def test_stable_far_beyond_the_explicit_limit(alpha):
    h, n = 0.01, 2000
    lam = 100.0 * pece_limit_closed_form(alpha) / h ** alpha
    F, J = linear(lam)
    s = design_scheme(alpha, h, n * h)
    sol = ImplicitFixedMemoryTrapezoid(s).solve(F, 1.0, n, jacobian=J)
    t, y = sol.t, sol.y
    assert np.all(np.abs(y) <= 1.0)
    tail = t >= 0.5 * t[-1]                 # y ~ 1e-7 there: the relative error is the test
    exact = mittag_leffler(-lam * t[tail] ** alpha, alpha, 1.0)
    assert np.max(np.abs(y[tail, 0] / exact - 1.0)) < 1e-4
    # the explicit PECE on the same scheme grows at this lambda
    with np.errstate(over="ignore", invalid="ignore"):
        ye = FullMemoryPECE(alpha, h).solve(F, 1.0, 400).y
    assert grows(ye).all()


def test_alpha_1_is_the_trapezoidal_rule():
    lam, h, n = 50.0, 0.1, 40                   # lambda h = 5 > 2: Heun is unstable here
    F, J = linear(lam)
    y = ImplicitFixedMemoryTrapezoid(design_scheme(1.0, h, n * h)).solve(F, 1.0, n, jacobian=J).y
    R = (1 - lam * h / 2) / (1 + lam * h / 2)
    assert np.allclose(y[:, 0], R ** np.arange(n + 1), rtol=1e-12, atol=1e-15)


def test_corrector_equation_is_solved():
    s = design_scheme(0.8, 0.05, 2.0)
    y0 = np.array([0.5, -0.5])
    it = ImplicitFixedMemoryIntegrator(s, y0, nonlinear_rhs(0.0, y0))
    for _ in range(30):
        t = it.next_time()
        C, w = it.known_part(), it.implicit_weight()
        y, iters = it.solve_corrector(t, nonlinear_rhs, nonlinear_jacobian)
        assert np.max(np.abs(y - C - w * nonlinear_rhs(t, y))) <= 1e-13
        assert iters <= 5                                  # Newton with the exact Jacobian
        it.commit(y, nonlinear_rhs(t, y))


def test_linear_problem_needs_one_newton_step():
    F, J = linear(3.0)
    iters = ImplicitFixedMemoryTrapezoid(design_scheme(0.7, 0.01, 1.0)).solve(F, 1.0, 100, jacobian=J).newton
    assert set(iters[1:]) == {2}                           # one step, one confirming step


def test_no_solution_raises():
    # y = C + w (y^2 + b) has no real root when 1 - 4 w (C + w b) < 0
    s = design_scheme(0.9, 0.1, 1.0)
    b = 1e3
    it = ImplicitFixedMemoryIntegrator(s, [1.0], [1.0 + b], graded_startup=False)
    with pytest.raises(NewtonStall):
        it.step(lambda t, y: y ** 2 + b, lambda t, y: np.array([[2.0 * y[0]]]), max_iter=30)

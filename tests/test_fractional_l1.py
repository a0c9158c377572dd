"""The L1 scheme (fogen.fractional.l1) against exact Caputo derivatives
(fogen.fractional.caputo.reference_signal): exact on continuous piecewise-linear
data with kinks at the nodes, order 2 - alpha on smooth functions, the backward
difference at alpha = 1, the fast sum equal to the direct one with graded start-up
nodes, and the error estimate |D_h - D_2h| tracking the actual error."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from fogen.core.symbols import TIME as t_sym
from fogen.core.symbols import unit_step as U
from fogen.fractional.caputo import reference_signal
from fogen.fractional.l1 import (
    MAX_NONUNIFORM, caputo_l1, caputo_l1_direct, l1_error_estimate, l1_error_series, uniform_start,
)
from support.helpers import graded_time_grid


def exact(expr, alpha, t):
    return reference_signal(expr, sp.nsimplify(alpha)).caputo(t)


def observed_orders(errors, ratio=2.0):
    e = np.asarray(errors)
    return np.log(e[:-1] / e[1:]) / np.log(ratio)


GRIDS = {
    "uniform": lambda: np.linspace(0.0, 3.0, 301),
    "graded": lambda: graded_time_grid(3.0, 0.01),
    "random": lambda: np.concatenate([[0.0], np.cumsum(np.random.default_rng(1).uniform(0.005, 0.05, 120))]),
}


# --- exactness --------------------------------------------------------------------------

@pytest.mark.parametrize("grid", sorted(GRIDS))
@pytest.mark.parametrize("alpha", [0.2, 0.5, 0.95])
def test_exact_on_linear_functions(grid, alpha):
    t = GRIDS[grid]()
    for expr in (3 - 2 * t_sym, 0.5 * t_sym, sp.Integer(7)):
        g = sp.lambdify(t_sym, expr, "numpy")(t) * np.ones_like(t)
        want = exact(expr, alpha, t)
        np.testing.assert_allclose(caputo_l1(t, g, alpha), want, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.3, 0.7])
def test_exact_on_piecewise_linear_data_with_kinks_at_nodes(alpha):
    # the L1 interpolant is the function itself: kinks at t = 1 and t = 2 (both nodes)
    t = np.linspace(0.0, 3.0, 151)
    expr = 1 + t_sym - 3 * (t_sym - 1) * U(t_sym - 1) + 2.5 * (t_sym - 2) * U(t_sym - 2)
    g = 1 + t - 3 * np.maximum(t - 1, 0) + 2.5 * np.maximum(t - 2, 0)
    np.testing.assert_allclose(caputo_l1(t, g, alpha), exact(expr, alpha, t), rtol=1e-10, atol=1e-12)


def test_alpha_one_is_the_backward_difference():
    t = np.linspace(0, 1, 11)
    g = t ** 3
    d = caputo_l1(t, g, 1.0)
    assert d[0] == 0.0
    np.testing.assert_allclose(d[1:], np.diff(g) / np.diff(t), rtol=1e-12)


# --- convergence -------------------------------------------------------------------------

@pytest.mark.parametrize("expr", [sp.sin(t_sym) + t_sym ** 2, sp.exp(-t_sym) * sp.cos(2 * t_sym)], ids=str)
@pytest.mark.parametrize("alpha", [0.3, 0.5, 0.8, 0.95])
def test_order_two_minus_alpha_on_smooth_functions(expr, alpha):
    f = sp.lambdify(t_sym, expr, "numpy")
    errors = []
    for N in (100, 200, 400, 800, 1600):
        t = np.linspace(0.0, 2.0, N + 1)
        errors.append(np.max(np.abs(caputo_l1(t, f(t), alpha) - exact(expr, alpha, t))))
    order = observed_orders(errors)
    assert order[-1] == pytest.approx(2 - alpha, abs=0.1), order
    assert np.all(np.diff(errors) < 0), errors


@pytest.mark.parametrize("alpha", [0.5, 0.95])
def test_graded_start_up_nodes_keep_the_order(alpha):
    expr = sp.sin(3 * t_sym) + t_sym ** 2
    f = sp.lambdify(t_sym, expr, "numpy")
    errors = []
    for h in (0.02, 0.01, 0.005, 0.0025):
        t = graded_time_grid(1.5, h)
        errors.append(np.max(np.abs(caputo_l1(t, f(t), alpha) - exact(expr, alpha, t))))
    assert observed_orders(errors)[-1] == pytest.approx(2 - alpha, abs=0.1), errors


# --- the fast sum ------------------------------------------------------------------------

def test_fast_sum_matches_the_direct_sum_with_graded_start_up_nodes():
    t = graded_time_grid(1.5, 0.01)
    assert uniform_start(t) == 16                        # 16 graded substeps, then uniform
    assert uniform_start(np.linspace(0, 1, 11)) == 0
    g = np.sin(3 * t) + t ** 1.5
    for alpha in (0.4, 0.95, 1.0):
        np.testing.assert_allclose(caputo_l1(t, g, alpha), caputo_l1_direct(t, g, alpha), rtol=1e-10, atol=1e-12)


def test_rejects_long_non_uniform_data_and_bad_input():
    bad = np.concatenate([[0.0], np.cumsum(np.random.default_rng(0).uniform(0.5, 1.5, MAX_NONUNIFORM + 100)) * 0.01])
    with pytest.raises(ValueError, match="not uniform"):
        caputo_l1(bad, bad, 0.5)
    with pytest.raises(ValueError, match="strictly increasing"):
        caputo_l1(np.array([0.0, 1.0, 1.0]), np.zeros(3), 0.5)
    with pytest.raises(ValueError, match="alpha"):
        caputo_l1(np.linspace(0, 1, 5), np.zeros(5), 1.5)


# --- the error estimate ------------------------------------------------------------------

@pytest.mark.parametrize("alpha", [0.5, 0.95])
def test_error_estimate_tracks_the_actual_error(alpha):
    # smooth g: D_h - D_2h = (2^(2-a) - 1) C h^(2-a) + o(h^(2-a)), the error of D_h being C h^(2-a)
    expr = sp.sin(t_sym) + t_sym ** 2
    f = sp.lambdify(t_sym, expr, "numpy")
    t = graded_time_grid(2.0, 0.0025)
    g = f(t)
    late = t >= 1.0
    actual = np.max(np.abs(caputo_l1(t, g, alpha) - exact(expr, alpha, t))[late])
    estimate = l1_error_estimate(t, g, alpha, late)
    assert estimate / actual == pytest.approx(2 ** (2 - alpha) - 1, rel=0.1)


def test_error_series_skips_the_start_up_nodes_and_vanishes_on_linear_data():
    t = graded_time_grid(1.0, 0.01)
    s = uniform_start(t)
    k, err = l1_error_series(t, 2 - 5 * t, 0.7)
    assert k[0] == s + 2 and np.all(np.diff(k) == 2)      # every other uniform node after t_s
    assert np.max(err) < 1e-12
    assert np.isnan(l1_error_estimate(t, t, 0.7, t < t[s]))  # only start-up nodes selected: nothing compared

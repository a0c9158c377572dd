"""Observed order of convergence as h halves.

Smooth solution y = t^2 of D^a y = Gamma(3)/Gamma(3-a) t^(2-a) - y + t^2:
expected order min(2, 1 + 2a) for this PECE (the predictor only
extrapolates f over the last step, its O(h^(1+a)) defect is multiplied by
the implicit weight ~h^a), against min(2, 1 + a) for the classic
Diethelm-Ford-Freed ABM (product-rectangle predictor over the whole history).
Non-smooth y = E_a(-t^a) ~ 1 - t^a/Gamma(1+a): uniform steps lose the order
near t = 0; the graded start-up recovers it.
"""

import math

import numpy as np
import pytest
from pymittagleffler import mittag_leffler

from fogen.fractional.abm import AdamsBashforthMoulton
from fogen.fractional.product_integration import FullMemoryPECE
from fogen.fractional.weights import graded_substeps

NS = [20, 40, 80, 160]


def _orders(errs):
    e = np.array(errs)
    return np.log2(e[:-1] / e[1:])


def _t2_problem(a):
    g = math.gamma(3.0) / math.gamma(3.0 - a)
    return lambda t, y: g * t ** (2.0 - a) - y + t * t


@pytest.mark.parametrize("alpha", [0.3, 0.5, 0.7, 0.9, 1.0])
def test_smooth_solution_order(alpha):
    f = _t2_problem(alpha)
    errs = []
    for n in NS:
        sol = FullMemoryPECE(alpha, 1.0 / n).solve(f, 0.0, n)
        errs.append(np.abs(sol.y[:, 0] - sol.t ** 2).max())
    p = _orders(errs)
    expected = min(2.0, 1.0 + 2.0 * alpha)
    assert p[-1] >= expected - 0.1
    assert p[-1] <= 2.2


@pytest.mark.parametrize("alpha", [0.3, 0.5])
def test_abm_baseline_order(alpha):
    f = _t2_problem(alpha)
    errs = []
    for n in NS:
        sol = AdamsBashforthMoulton(alpha, 1.0 / n).solve(f, 0.0, n)
        errs.append(np.abs(sol.y[:, 0] - sol.t ** 2).max())
    p = _orders(errs)
    assert abs(p[-1] - min(2.0, 1.0 + alpha)) <= 0.15


def test_nonsmooth_solution_graded_startup():
    a = 0.5
    f = lambda t, y: -y
    eg, ep = [], []
    for n in [20, 40, 80, 160, 320]:
        h = 1.0 / n
        for graded, errs in ((True, eg), (False, ep)):
            tau = graded_substeps(h, 16, 3.0, 4) if graded else None
            sol = FullMemoryPECE(a, h, tau=tau).solve(f, 1.0, 4 * n)
            errs.append(np.abs(sol.y[:, 0] - mittag_leffler(-(sol.t ** a), a, 1.0).real).max())
    assert all(g * 3 <= p for g, p in zip(eg[1:], ep[1:]))
    assert _orders(eg)[-1] >= 1.5           # measured 1.62, 1.95 on the last two halvings
    assert _orders(ep).max() <= 1.3         # plain steps: ~0.5 .. 1.2

"""Fixed-memory integrator vs the full-memory reference (same scheme, same
grid, exact weights over the whole history)."""

import numpy as np
import pytest

from support.c_integrator import CIntegrator
from fogen.fractional.fixed_memory import FixedMemoryPECE, design_scheme
from fogen.fractional.product_integration import FullMemoryPECE

H = 0.01


def lin(t, y):
    return -y


def chua(t, x):
    x1, x2, x3 = x
    return np.array([x2 + (10.0 / 7.0) * (x1 - x1 ** 3), x3 + 10.0 * x1 - x2, -(100.0 / 7.0) * x2])


def _full_memory(scheme, f, y0, n, graded):
    """(t, y) of the full-memory reference on the scheme's grid."""
    sol = FullMemoryPECE(scheme.alpha, scheme.h, tau=scheme.startup(graded).tau).solve(f, y0, n)
    return sol.t, sol.y


@pytest.mark.parametrize("alpha", [0.5, 0.95])
def test_c_fixed_vs_full_1e5_steps(alpha):
    n = 100_000
    s = design_scheme(alpha, H, n * H)
    assert s.memory_per_state <= 72
    t, y, beyond = CIntegrator(s, 1).run(0, [1.0], [1.0], n * H, graded=True)
    tr, yr = _full_memory(s, lin, 1.0, n, True)
    assert len(t) == len(tr) - 1 and np.allclose(t, tr[1:], rtol=1e-15, atol=0)
    assert np.abs(y - yr[1:]).max() <= 1e-8
    assert not beyond.any()


@pytest.mark.parametrize("alpha", [0.3, 0.7, 0.9])
@pytest.mark.parametrize("graded", [True, False])
def test_python_fixed_vs_full(alpha, graded):
    n = 20_000
    s = design_scheme(alpha, H, n * H)
    sol = FixedMemoryPECE(s, graded).solve(lin, 1.0, n)
    t, y = sol.t, sol.y
    tr, yr = _full_memory(s, lin, 1.0, n, graded)
    assert np.array_equal(t, tr)
    assert np.abs(y - yr).max() <= 1e-8


def test_chua_hartley_uncontrolled():
    """The paper's plant, alpha = 0.98, x0 = [0.8, -2, 1], t <= 5.

    |f| reaches ~53 here and the flow amplifies differences, so the kernel
    tolerance is taken 10x tighter than the default (tol is relative to the
    kernel; the deviation in x scales with |f|): <= 1e-8 up to t = 5.  With
    the default tol = 1e-9 the same holds up to t = 2 (7.9e-8 at t = 5)."""
    alpha, T = 0.98, 5.0
    x0 = [0.8, -2.0, 1.0]
    n = int(round(T / H))
    for tol, t_ok in ((1e-10, 5.0), (1e-9, 2.0)):
        s = design_scheme(alpha, H, T, tol)
        for graded in (True, False):
            t, y, _ = CIntegrator(s, 3).run(1, [0.0], x0, T, graded=graded)
            tr, yr = _full_memory(s, chua, x0, n, graded)
            dev = np.abs(y - yr[1:]).max(axis=1)
            assert dev[t <= t_ok + 1e-12].max() <= 1e-8
            assert np.abs(yr).max() > 1.0          # a non-trivial trajectory


@pytest.mark.parametrize("alpha", [0.5, 0.9])
def test_design_horizon_default_margin(alpha):
    """Designed for T: within tolerance (and not flagged) up to 10 T."""
    T = 10.0
    s = design_scheme(alpha, H, T)
    assert s.valid_horizon >= 10 * T
    n = int(round(10 * T / H))
    t, y, beyond = CIntegrator(s, 1).run(0, [1.0], [1.0], 10 * T, graded=True)
    tr, yr = _full_memory(s, lin, 1.0, n, True)
    assert np.abs(y - yr[1:]).max() <= 1e-8
    assert not beyond.any()


@pytest.mark.parametrize("alpha", [0.5, 0.9])
def test_past_the_horizon_is_reported(alpha):
    """margin = 1: the kernel is fitted on [K h, T] only.  Up to valid_horizon
    the deviation is within tolerance; past it the deviation grows and
    beyond_horizon is raised (and stays raised)."""
    T = 10.0
    s = design_scheme(alpha, H, T, margin=1.0)
    assert T <= s.valid_horizon < 1.2 * T
    t, y, beyond = CIntegrator(s, 1).run(0, [1.0], [1.0], 10 * T, graded=False)
    tr, yr = _full_memory(s, lin, 1.0, int(round(10 * T / H)), False)
    dev = np.abs(y[:, 0] - yr[1:, 0])
    inside = t <= s.valid_horizon
    assert dev[inside].max() <= 1e-8
    assert not beyond[inside].any()
    assert beyond[~inside].all()
    assert dev.max() > 1e-6                      # the flag is there for a reason
    # the Python twin reports the same
    flags = FixedMemoryPECE(s, graded_startup=False).solve(lin, 1.0, int(round(2 * T / H))).beyond
    assert np.array_equal(flags[1:], beyond[: len(flags) - 1])

"""Accuracy against exact solutions, alpha in {0.3, 0.5, 0.7, 0.9, 0.95, 1}.

    D^a y = -y,  y(0) = 1:  y = E_a(-t^a)            (Mittag-Leffler)
    D^a y = Gamma(b+1)/Gamma(b+1-a) t^(b-a):  y = t^b  (b = 2, 3, 1.5)

The C integrator (built from the template) is run with h = 0.01 to t = 20;
thresholds are about twice the measured errors (docs/integrator.md).
"""

import math

import numpy as np
import pytest
from pymittagleffler import mittag_leffler

from fogen.fractional.abm import AdamsBashforthMoulton
from support.c_integrator import CIntegrator
from fogen.fractional.fixed_memory import design_scheme
from fogen.fractional.product_integration import FullMemoryPECE
from fogen.fractional.weights import graded_substeps

H = 0.01
T = 20.0
ALPHAS = [0.3, 0.5, 0.7, 0.9, 0.95, 1.0]

# measured max |error| (graded, plain) and max over t >= 1 (graded)
ML_BOUNDS = {
    0.3: (1.2e-3, 6.5e-3, 1.2e-5),
    0.5: (1.0e-4, 1.7e-3, 8.0e-6),
    0.7: (2.0e-5, 2.4e-4, 1.0e-5),
    0.9: (9.0e-6, 1.7e-5, 8.0e-6),
    0.95: (7.5e-6, 1.0e-5, 7.0e-6),
    1.0: (1.3e-5, 1.3e-5, 1.3e-5),
}


def _ml(t, a):
    return mittag_leffler(-(t ** a), a, 1.0).real


def _c(alpha, dim=1):
    return CIntegrator(design_scheme(alpha, H, T), dim)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_mittag_leffler(alpha):
    ci = _c(alpha)
    g_max, p_max, late = ML_BOUNDS[alpha]
    t, y, _ = ci.run(0, [1.0], [1.0], T, graded=True)
    e = np.abs(y[:, 0] - _ml(t, alpha))
    assert t[-1] == pytest.approx(T)
    assert e.max() <= g_max
    assert e[t >= 1].max() <= late
    t, y, _ = ci.run(0, [1.0], [1.0], T, graded=False)
    assert np.all(np.abs(t / H - np.round(t / H)) < 1e-9)      # nodes on the h grid only
    assert np.abs(y[:, 0] - _ml(t, alpha)).max() <= p_max


def test_graded_startup_meets_1e_4_at_alpha_half():
    """Whole run, t = 0 included: max error <= 1e-4 at alpha = 0.5, h = 0.01
    (graded start-up); without it the first steps are ~8e-4 off."""
    ci = _c(0.5)
    t, y, _ = ci.run(0, [1.0], [1.0], T, graded=True)
    e_g = np.abs(y[:, 0] - _ml(t, 0.5)).max()
    t, y, _ = ci.run(0, [1.0], [1.0], T, graded=False)
    e_p = np.abs(y[:, 0] - _ml(t, 0.5)).max()
    assert e_g <= 1e-4
    assert e_p > 5 * e_g


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("beta", [2.0, 3.0, 1.5])
def test_power_source(alpha, beta):
    A = math.gamma(beta + 1) / math.gamma(beta + 1 - alpha)
    ci = _c(alpha)
    t, y, _ = ci.run(2, [A, beta - alpha, 0.0], [0.0], T, graded=False)
    rel = np.abs(y[:, 0] - t ** beta) / np.maximum(t ** beta, 1.0)
    bound = {2.0: 3.5e-5, 3.0: 1.0e-4, 1.5: 6.0e-4}[beta]
    assert rel.max() <= bound
    if beta == 2.0 and alpha == 1.0:
        assert rel.max() < 1e-13          # trapezoid is exact for linear f


@pytest.mark.parametrize("alpha", [0.5, 0.9])
def test_reference_and_abm_accuracy(alpha):
    f = lambda t, y: -y
    n = 1000
    ref = FullMemoryPECE(alpha, H, tau=graded_substeps(H, 16, 3.0, 4)).solve(f, 1.0, n)
    assert np.abs(ref.y[:, 0] - _ml(ref.t, alpha)).max() <= ML_BOUNDS[alpha][0]
    abm = AdamsBashforthMoulton(alpha, H).solve(f, 1.0, n)
    assert np.abs(abm.y[:, 0] - _ml(abm.t, alpha)).max() <= ML_BOUNDS[alpha][1]


@pytest.mark.parametrize("alpha", [0.5, 0.9])
def test_source_only_problem_same_as_abm_corrector(alpha):
    """With f = f(t) both PECE schemes reduce to the product-trapezoidal
    quadrature, so reference and ABM agree to rounding."""
    A = math.gamma(3.0) / math.gamma(3.0 - alpha)
    f = lambda t, y: A * t ** (2.0 - alpha) + 0.0 * y
    ref = FullMemoryPECE(alpha, H).solve(f, 0.0, 2000)
    abm = AdamsBashforthMoulton(alpha, H).solve(f, 0.0, 2000)
    assert np.allclose(ref.t, abm.t, rtol=0, atol=1e-12)
    assert np.abs(ref.y - abm.y).max() <= 1e-12 * np.abs(ref.y).max()

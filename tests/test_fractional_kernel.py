"""Sum-of-exponentials kernel design (fogen/fractional/kernel.py)."""

import math

import numpy as np
import pytest

from fogen.fractional.fixed_memory import design_scheme
from fogen.fractional.kernel import braess_estimate, design_soe

H = 0.01


@pytest.mark.parametrize("alpha", [0.3, 0.5, 0.7, 0.9, 0.95, 0.98])
def test_relative_error_within_tol_on_fit_interval(alpha):
    soe = design_soe(alpha, 4 * H, 1e4, 1e-9)
    tau = np.geomspace(soe.tau_min, soe.tau_max, 20000)
    assert np.abs(soe.rel_err(tau)).max() <= 1e-9
    assert all(l > 0 for l in soe.lam)
    # a few modes above the Braess-Hackbusch estimate of the best count
    assert soe.modes <= braess_estimate(soe.tau_max / soe.tau_min, 1e-9) + 8


def test_mode_count_grows_with_log_range_and_accuracy():
    m = [design_soe(0.5, 4 * H, T, 1e-9).modes for T in (1e2, 1e3, 1e4)]
    assert m[0] < m[1] < m[2]
    assert design_soe(0.5, 4 * H, 1e3, 1e-6).modes < m[1]


@pytest.mark.parametrize("alpha", [0.5, 0.95])
def test_scheme_memory_and_validity(alpha):
    s = design_scheme(alpha, H, 1e4)              # 10^6 steps
    assert s.memory_per_state == s.K + s.M + 2 <= 72
    assert s.valid_horizon >= 10 * s.horizon      # margin 10 by default
    assert s.horizon_steps == math.floor(s.valid_horizon / H * (1 + 1e-12))
    assert s.kernel_rel_err <= s.tol


def test_design_is_deterministic_and_cached():
    a = design_scheme(0.7, H, 100.0)
    b = design_scheme.__wrapped__(0.7, H, 100.0)
    assert a == b


def test_alpha_one_has_no_fractional_memory():
    s = design_scheme(1.0, H, 100.0)
    assert s.classical and s.M == 0 and s.K == 1 and s.memory_per_state == 2
    assert s.graded is None and s.plain is None


def test_bad_arguments():
    with pytest.raises(ValueError):
        design_scheme(0.0, H, 10.0)
    with pytest.raises(ValueError):
        design_scheme(1.2, H, 10.0)
    with pytest.raises(ValueError):
        design_scheme(0.5, -H, 10.0)

"""Stability limits of the PECE and of the sampled (ZOH) loop: closed forms
against bisection on runs of the actual integrators, a = 1 values, scale
invariance in h, the bracketing property, and the design rules built on them."""

import math

import numpy as np
import pytest

from fogen.fractional import stability as S

RTOL = 1e-4          # bisection width used below


def test_closed_forms_at_alpha_1():
    # Heun on y' = -lambda y: |1 - z + z^2/2| <= 1 iff z <= 2; forward Euler (ZOH at a = 1): |1 - z| <= 1
    assert S.pece_limit_closed_form(1.0) == 2.0
    assert abs(S.zoh_limit_closed_form(1.0) - 2.0) < 1e-14


def test_zoh_closed_form_tends_to_1_as_alpha_to_0():
    # a -> 0: x_n = x0 - z x_{n-1} (b_1 = 1, b_k -> 0): stable for z < 1
    assert abs(S.zoh_limit_closed_form(1e-4) - 1.0) < 1e-3


def test_closed_forms_increase_with_alpha_and_zoh_is_the_smaller():
    # (lambda*_ZOH has a shallow minimum 0.996 near a = 0.07; increasing from a = 0.1 on)
    a = np.linspace(0.1, 0.999, 40)
    zoh = np.array([S.zoh_limit_closed_form(v) for v in a])
    pece = np.array([S.pece_limit_closed_form(v) for v in a])
    assert np.all(np.diff(zoh) > 0) and np.all(np.diff(pece) > 0)
    assert np.all(zoh < pece)
    assert S.sampled_limit(0.95) == S.zoh_limit_closed_form(0.95)


@pytest.mark.parametrize("memory", ["fixed", "full"])
def test_pece_runs_at_alpha_1_give_heun_limit(memory):
    assert abs(S.pece_stability_limit(1.0, memory=memory, steps=2048) - 2.0) <= RTOL * 2.0


@pytest.mark.parametrize("substeps", [None, 1, 4])
def test_zoh_runs_at_alpha_1_give_2(substeps):
    assert abs(S.zoh_stability_limit(1.0, substeps, steps=1024) - 2.0) <= RTOL * 2.0


def test_zoh_left_jump_at_alpha_1_is_the_smeared_limit():
    # storing the old u at the sample node: x_{k+1} = x_k - z (1 - 1/(2m)) x_k - z/(2m) x_{k-1},
    # whose root -1 sits at z = 2 / (1 - 1/m)
    m = 4
    assert abs(S.zoh_stability_limit(1.0, m, steps=1024, jump="left") - 2.0 / (1 - 1 / m)) <= 2 * RTOL * 2.0


@pytest.mark.parametrize("alpha, steps", [(0.3, 16384), (0.7, 4096), (0.95, 4096)])
def test_pece_runs_match_closed_form(alpha, steps):
    # small alpha: the growth just above the limit is slow, so the run must be longer
    ref = S.pece_limit_closed_form(alpha)
    for memory in ("fixed", "full"):
        assert abs(S.pece_stability_limit(alpha, memory=memory, steps=steps) / ref - 1.0) <= 2 * RTOL


@pytest.mark.parametrize("alpha", [0.3, 0.7, 0.95])
def test_zoh_runs_match_closed_form(alpha):
    ref = S.zoh_limit_closed_form(alpha)
    assert abs(S.zoh_stability_limit(alpha) / ref - 1.0) <= 2 * RTOL
    # plant integrated by the PECE on h/10 with the averaged jump node
    assert abs(S.zoh_stability_limit(alpha, 10, steps=1024) / ref - 1.0) <= 3e-3


@pytest.mark.parametrize("alpha", [0.5, 0.95])
def test_limits_are_scale_invariant_in_h(alpha):
    # same number of steps, so also the same kernel fit in units of h
    base = S.pece_stability_limit(alpha, h=1.0, steps=2048, rtol=1e-6)
    for h in (1e-3, 0.05):
        assert abs(S.pece_stability_limit(alpha, h=h, steps=2048, rtol=1e-6) / base - 1.0) <= 2e-6
    zb = S.zoh_stability_limit(alpha, h=1.0, steps=2048, rtol=1e-6)
    assert abs(S.zoh_stability_limit(alpha, h=1e-3, steps=2048, rtol=1e-6) / zb - 1.0) <= 2e-6


def test_fixed_memory_limit_does_not_depend_on_the_kernel_fit():
    # the kernel fitted for a 10^6-step horizon (the target's tables) vs for the run only
    a, h = 0.95, 0.01
    long_fit = S.pece_stability_limit(a, h=h, horizon=1e6 * h, steps=2048)
    assert abs(long_fit / S.pece_limit_closed_form(a) - 1.0) <= 2 * RTOL


@pytest.mark.parametrize("alpha", [0.5, 0.95])
def test_stable_set_is_an_interval(alpha):
    """Bracketing: every z below the limit decays, every z above (up to 3x) grows."""
    for run, lim in ((lambda z: S._run_pece(alpha, z, "full", 2048, 1.0, None, 1e-9, 4),
                      S.pece_limit_closed_form(alpha)),
                     (lambda z: S._run_zoh(alpha, z, None, 2048, 1.0, 1e-9),
                      S.zoh_limit_closed_form(alpha))):
        below = lim * np.linspace(0.02, 0.995, 40)
        above = lim * np.linspace(1.005, 3.0, 40)
        assert not S.grows(run(below)).any()
        assert S.grows(run(above)).all()


def test_grows_ignores_amplitude_and_rounding_floor():
    n = 400
    k = np.arange(n)[:, None]
    decaying = (-0.9) ** k * np.array([1.0, 1e-8, 1e8])
    growing = 1.01 ** k * np.array([1.0, 1e-8, 1e8])
    assert not S.grows(decaying).any()
    assert S.grows(growing).all()
    noise = np.zeros((n, 1))
    noise[0] = 1.0
    noise[-1] = 1e-14          # decayed into rounding noise: not growth
    assert not S.grows(noise).any()
    bad = np.ones((n, 1))
    bad[n // 2] = np.nan
    assert S.grows(bad).all()


def test_auto_boundary_layer_puts_the_fast_mode_at_the_margin():
    a, h, D_max, k0 = 0.95, 0.01, 20.0, 32.0
    eps = S.auto_boundary_layer(a, h, D_max, k0)
    assert math.isclose(S.loop_gain_product(a, h, k0, D_max, eps), 0.5 * S.sampled_limit(a), rel_tol=1e-12)
    # a smaller margin needs a thicker layer; a shorter period a thinner one
    assert S.auto_boundary_layer(a, h, D_max, k0, margin=0.25) > eps
    assert S.auto_boundary_layer(a, h / 10, D_max, k0) < eps
    with pytest.raises(ValueError):
        S.auto_boundary_layer(a, 0.1, D_max, k0)      # k0 h^a = 3.6 > lambda*/2
    s_max = S.robust_slope_bound(a, h, k0)
    assert math.isclose((k0 + s_max) * h ** a, 0.5 * S.sampled_limit(a), rel_tol=1e-12)
    assert math.isclose(D_max / s_max, eps, rel_tol=1e-12)


def test_onset_time_is_where_the_gain_reaches_the_limit():
    a, h, D, decay, k0 = 0.95, 0.01, 3.0, 1.0, 32.0
    t = S.onset_time(a, h, D, decay, k0)
    assert math.isclose((k0 + D * math.exp(decay * t)) * h ** a, S.sampled_limit(a), rel_tol=1e-12)
    assert S.onset_time(a, h, 0.0, decay) == math.inf
    assert S.onset_time(a, 1.0, 1e3, decay) == 0.0

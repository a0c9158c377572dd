"""D^α r: closed forms and the numerical fallback against an independent mpmath
quadrature of the Caputo integral, Mittag-Leffler accuracy, and the classic mistake
(the phase-shifted steady state in place of the Caputo derivative from 0)."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
import sympy as sp

from fogen.core.errors import FogenError
from fogen.fractional.caputo import mittag_leffler, reference_signal, signal_function
from fogen.core.symbols import TIME as t
from fogen.core.symbols import unit_step as U

R = sp.Rational
ALPHAS = [R(3, 10), R(1, 2), R(19, 20)]


# ---------------------------------------------------------------- independent reference

def _mp_heaviside(x, h0=sp.S.Half):
    return mp.mpf(1) if x > 0 else (mp.mpf(float(h0)) if x == 0 else mp.mpf(0))


def mp_caputo(expr, alpha, tt, jumps=(), dps=30, piece=2.0):
    """(1/Γ(1−α)) [∫_0^t (t−s)^{−α} r'(s) ds + Σ_{t_j<t} J_j (t−t_j)^{−α}] with mpmath.quad at
    `dps` digits: s = t − u, split every `piece` and at the jumps (the integrand oscillates);
    on the first piece u = v^{1/(1−α)} removes the kernel singularity. `jumps` = [(t_j, J_j)]
    is given by hand, r' is sympy's derivative with the Dirac deltas dropped."""
    alpha = R(alpha)
    dr = sp.diff(expr, t).replace(sp.DiracDelta, lambda *a: sp.S.Zero)
    if tt == 0:
        return 0.0
    with mp.workdps(dps):
        f = sp.lambdify(t, dr, modules=[{"Heaviside": _mp_heaviside}, "mpmath"])
        a = mp.mpf(alpha.p) / alpha.q
        T = mp.mpf(tt)
        cuts = {k * piece for k in range(1, int(tt / piece) + 1) if k * piece < tt}
        cuts |= {tt - tj for tj, _ in jumps if 0 < tj < tt}
        pts = [mp.mpf(0)] + [mp.mpf(c) for c in sorted(cuts)] + [T]
        I = mp.quad(lambda v: f(T - v ** (1 / (1 - a))), [0, pts[1] ** (1 - a)]) / (1 - a)
        if len(pts) > 2:
            I += mp.quad(lambda u: u ** (-a) * f(T - u), pts[1:])
        for tj, J in jumps:
            if tj < tt:
                I += J * (T - mp.mpf(tj)) ** (-a)
        return float(mp.re(I) / mp.gamma(1 - a))


def mp_reference(expr, alpha, ts, jumps=()):
    return np.array([mp_caputo(expr, alpha, float(x), jumps) for x in ts])


# ---------------------------------------------------------------- closed forms

CLOSED = [sp.sin(t / 2), sp.cos(2 * t), 3 + t**2, sp.exp(-t), 2 * sp.sin(t) + t / 2]
T_CLOSED = [0.0, 1e-3, 0.7, 5.0, 40.0]


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("expr", CLOSED, ids=str)
def test_closed_forms_match_mpmath(expr, alpha):
    ref_sig = reference_signal(expr, alpha)
    assert ref_sig.method == "exact" and ref_sig.tolerance == 0.0
    got = ref_sig.caputo(np.array(T_CLOSED))
    want = mp_reference(expr, alpha, T_CLOSED)
    assert np.all(np.abs(got - want) <= 1e-12 * np.maximum(1.0, np.abs(want))), (got, want)
    assert got[0] == 0.0


@pytest.mark.parametrize("expr", [t * sp.exp(-t), t**2 * sp.sin(t), sp.exp(-t / 2) * sp.sin(2 * t),
                                  sp.sin(3 * t + 1), sp.sin(t) ** 2, 2**(t / 3), t**R(3, 2),
                                  U(t - 2) * sp.exp(-t) * sp.sin(3 * t), U(5 - t) * sp.cos(t)], ids=str)
def test_more_closed_forms(expr):
    """Leibniz products t^k g, damped oscillations, phases, powers of trig, b^t, t^p, shifted steps."""
    alpha = R(1, 2)
    ref_sig = reference_signal(expr, alpha)
    assert ref_sig.method == "exact"
    ts = [0.0, 0.7, 2.5, 6.0, 40.0]
    jumps = [(2.0, math.exp(-2) * math.sin(6))] if expr.has(sp.Heaviside) and expr.has(sp.exp) else \
        [(5.0, -math.cos(5))] if expr.has(sp.Heaviside) else []
    got = ref_sig.caputo(np.array(ts))
    want = mp_reference(expr, alpha, ts, jumps)
    assert np.all(np.abs(got - want) <= 1e-12 * np.maximum(1.0, np.abs(want))), (got, want)


@pytest.mark.parametrize("expr", CLOSED + [U(t - 1) * sp.sin(t), sp.atan(t)], ids=str)
def test_alpha_one_is_the_derivative(expr):
    ref_sig = reference_signal(expr, 1)
    assert ref_sig.method == "exact" and ref_sig.alpha == 1
    ts = np.array([0.0, 0.3, 0.7, 1.5, 5.0, 40.0])
    want = sp.lambdify(t, sp.diff(expr, t).replace(sp.DiracDelta, lambda *a: 0).replace(
        sp.Heaviside, lambda *a: sp.Piecewise((1, a[0] >= 0), (0, True))), "numpy")(ts)
    np.testing.assert_allclose(ref_sig.caputo(ts), np.broadcast_to(want, ts.shape), rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("alpha", ALPHAS + [1])
def test_constant_has_zero_derivative(alpha):
    ts = np.linspace(0, 50, 101)
    for c in (sp.Integer(3), sp.Integer(0), sp.pi, sp.Rational(-7, 2)):
        ref_sig = reference_signal(c, alpha)
        assert ref_sig.method == "exact"
        assert np.array_equal(ref_sig.caputo(ts), np.zeros_like(ts))
        assert np.allclose(ref_sig.value(ts), float(c))
    # the constant part of a sum drops out
    a = reference_signal(5 + sp.sin(t), alpha).caputo(ts)
    b = reference_signal(sp.sin(t), alpha).caputo(ts)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)


# ---------------------------------------------------------------- numerical fallback

T_NUM = [0.0, 1e-3, 0.7, 1.0 + 1e-6, 1.5, 5.0, 17.3, 40.0]
NUMERICAL = [(sp.atan(t), []), (sp.sin(t) / (1 + t), []), (U(t - 1) * sp.sin(t), [(1.0, math.sin(1.0))])]


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("case", NUMERICAL, ids=lambda c: str(c[0]))
def test_numerical_matches_mpmath(case, alpha):
    expr, jumps = case
    ref_sig = reference_signal(expr, alpha, _force_numerical=True)
    assert ref_sig.method == "numerical" and ref_sig.tolerance == 1e-10
    got, estimate = ref_sig.caputo_with_error(np.array(T_NUM))
    want = mp_reference(expr, alpha, T_NUM, jumps)
    assert estimate <= ref_sig.tolerance
    assert np.max(np.abs(got - want)) <= ref_sig.tolerance, np.abs(got - want)


def test_non_closed_forms_go_numerical():
    for expr in (sp.atan(t), sp.sin(t) / (1 + t), sp.tan(t / 50), sp.sqrt(1 + t), U(t**2 - 4) * t):
        assert reference_signal(expr, R(1, 2)).method == "numerical"
    # mixed: the closed-form part stays exact, only the rest is integrated
    mixed = reference_signal(sp.sin(t) + sp.atan(t), R(1, 2))
    assert mixed.method == "numerical"
    ts = np.linspace(0, 30, 301)
    both = reference_signal(sp.sin(t), R(1, 2)).caputo(ts) + reference_signal(sp.atan(t), R(1, 2)).caputo(ts)
    np.testing.assert_allclose(mixed.caputo(ts), both, rtol=0, atol=1e-10)


def test_looser_tolerance_is_met():
    expr, alpha = sp.sin(t) / (1 + t), R(1, 2)
    ref_sig = reference_signal(expr, alpha, tol=1e-6)
    assert ref_sig.tolerance == 1e-6
    ts = [0.7, 5.0, 40.0]
    assert np.max(np.abs(ref_sig.caputo(np.array(ts)) - mp_reference(expr, alpha, ts))) <= 1e-6


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("expr", CLOSED + [U(t - 1) * sp.sin(t), t * sp.exp(-t / 3) * sp.cos(t)], ids=str)
def test_exact_and_numerical_agree(expr, alpha):
    ts = np.linspace(0, 40, 4001)
    exact = reference_signal(expr, alpha)
    num = reference_signal(expr, alpha, _force_numerical=True)
    assert exact.method == "exact" and num.method == "numerical"
    assert np.max(np.abs(exact.caputo(ts) - num.caputo(ts))) <= num.tolerance


def test_numerical_on_many_points():
    """10^5 samples in one call: agrees with the exact path everywhere, and with
    per-sample calls (the cache of panels grows with t)."""
    expr, alpha = 2 * sp.sin(t) + t / 2, R(19, 20)
    ts = np.linspace(0, 100, 100_001)
    num = reference_signal(expr, alpha, _force_numerical=True)
    got, estimate = num.caputo_with_error(ts)
    assert estimate <= num.tolerance
    sub = slice(0, None, 7)
    assert np.max(np.abs(got[sub] - reference_signal(expr, alpha).caputo(ts[sub]))) <= num.tolerance
    single = reference_signal(expr, alpha, _force_numerical=True)
    idx = np.arange(0, 100_001, 2500)
    one_by_one = np.array([single.caputo(np.array([ts[i]]))[0] for i in idx])
    assert np.max(np.abs(one_by_one - got[idx])) <= num.tolerance


def test_jump_convention():
    """A jump J at t_j adds J (t − t_j)^{−α}/Γ(1−α) for t > t_j only (finite at t_j itself)."""
    alpha = R(1, 2)
    for force in (False, True):
        ref_sig = reference_signal(2 * U(t - 3), alpha, _force_numerical=force)
        ts = np.array([0.0, 2.0, 3.0, 3.25, 7.0])
        want = np.where(ts > 3, 2 * np.maximum(ts - 3, 1e-300) ** -0.5 / math.gamma(0.5), 0.0)
        np.testing.assert_allclose(ref_sig.caputo(ts), want, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------- the common mistake

@pytest.mark.parametrize("alpha", ALPHAS)
def test_caputo_of_sin_is_not_the_steady_state(alpha):
    """D^α sin(ωt) from 0 ≠ ω^α sin(ωt + απ/2): the gap is large at t = 1 and decays like
    the memory tail t^{−1−α}/(ω |Γ(−α)|)."""
    w, a = 0.5, float(alpha)
    ref_sig = reference_signal(sp.sin(w * t), alpha)
    ts = np.array([1.0, 20.0, 320.0])
    gap = np.abs(ref_sig.caputo(ts) - w**a * np.sin(w * ts + a * np.pi / 2))
    assert gap[0] > 0.01
    assert gap[0] > gap[1] > gap[2] and gap[2] < gap[0] / 50
    tail = ts[2] ** (-1 - a) / (w * abs(math.gamma(-a)))
    assert abs(gap[2] - tail) < 0.05 * tail


# ---------------------------------------------------------------- Mittag-Leffler

def _ml_mp(z, a, b):
    """E_{2,b}(z) = 1F2(1; b/2, (b+1)/2; z/4)/Γ(b), E_{1,b}(z) = 1F1(1; b; z)/Γ(b)."""
    b = mp.mpf(b)
    if a == 2:
        return mp.hyp1f2(1, b / 2, (b + 1) / 2, z / 4) / mp.gamma(b)
    return mp.hyp1f1(1, b, z) / mp.gamma(b)


@pytest.mark.parametrize("alpha", [0.05, 0.3, 0.5, 0.95, 0.999])
def test_mittag_leffler_large_negative_arguments(alpha):
    """E_{2,β}(−ω²t²) down to −1e4 (ω = 2, t = 50) and beyond, E_{1,β} on the negative axis
    and off it, both sides of the |z| = 1 switch to the power series."""
    z2 = -np.concatenate([[0.0, 1e-8, 0.5, 0.999999, 1.000001], np.logspace(0.5, 5, 12)])
    z1 = np.concatenate([z2[:12], [0.7, 3.0, 20.0]]).astype(complex)
    z1 = np.concatenate([z1, (-0.5 + 2j) * np.array([0.3, 5.0, 50.0])])
    with mp.workdps(30):
        for a, zs, bs in ((2, z2, (2 - alpha, 3 - alpha, 1 - alpha)), (1, z1, (2 - alpha, 1 - alpha))):
            for b in bs:
                got = mittag_leffler(zs, a, b)
                want = np.array([complex(_ml_mp(mp.mpc(complex(z)), a, b)) for z in zs])
                err = np.abs(got - want)
                assert np.all(err <= 5e-13 * np.maximum(1.0, np.abs(want))), (a, b, err.max())


# ---------------------------------------------------------------- evaluation and errors

def test_signal_function():
    f = signal_function(U(t - 1) * sp.sin(t) + 2 * U(3 - t))
    ts = np.array([[0.0, 1.0], [2.0, 3.0]])
    want = np.array([[2.0, math.sin(1.0) + 2], [math.sin(2.0) + 2, math.sin(3.0) + 2]])
    np.testing.assert_allclose(f(ts), want, rtol=1e-15)
    assert f(ts).shape == (2, 2)
    assert signal_function(sp.Integer(4))(np.zeros(3)).tolist() == [4.0, 4.0, 4.0]
    d = signal_function(sp.sin(t) + sp.cos(t) + 2 * U(t - 15))             # the paper's d(t)
    np.testing.assert_allclose(d(np.array([14.999, 15.0])),
                               [math.sin(14.999) + math.cos(14.999), math.sin(15) + math.cos(15) + 2])
    ref_sig = reference_signal(U(t - 1) * sp.sin(t), R(1, 2))
    np.testing.assert_allclose(ref_sig.value(np.array([0.5, 1.0, 2.0])), [0.0, math.sin(1.0), math.sin(2.0)])


def test_bad_inputs():
    with pytest.raises(TypeError):
        reference_signal("sin(t)", R(1, 2))
    with pytest.raises(TypeError):
        signal_function("t")
    with pytest.raises(FogenError):
        reference_signal(sp.sin(t), 0)
    with pytest.raises(FogenError):
        reference_signal(sp.sin(t), R(3, 2))
    with pytest.raises(FogenError, match="TIME"):
        reference_signal(sp.sin(sp.Symbol("t")), R(1, 2))
    with pytest.raises(FogenError):
        signal_function(sp.Symbol("x1") * t)
    with pytest.raises(ValueError):
        reference_signal(sp.sin(t), R(1, 2)).caputo(np.array([-1.0]))
    assert reference_signal(sp.sin(t), 0.95).alpha == R(19, 20)


def test_without_pymittagleffler_closed_forms_go_numerical(monkeypatch):
    import fogen.fractional.caputo as ref_mod
    monkeypatch.setattr(ref_mod, "_HAVE_ML", False)
    ts = np.linspace(0, 20, 201)
    num = reference_signal(sp.sin(t / 2) + t**2, R(1, 2))
    assert num.method == "numerical"
    monkeypatch.setattr(ref_mod, "_HAVE_ML", True)
    exact = reference_signal(sp.sin(t / 2) + t**2, R(1, 2))
    assert exact.method == "exact"
    assert np.max(np.abs(num.caputo(ts) - exact.caputo(ts))) <= num.tolerance

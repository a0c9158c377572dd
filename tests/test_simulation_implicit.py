"""The implicit continuous-time reference: its product rules (fogen.fractional.implicit:
order of convergence on Mittag-Leffler solutions, agreement with the explicit full-memory
PECE where both are stable, stability where the explicit one is not, algebraic unknowns)
and the joint closed loop of fogen.simulation.implicit through
`simulate(..., mode="joint", solver=...)` (sg solved exactly, agreement with the emitted C's
PECE, the sidecar, the CLI)."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from fogen.fractional.caputo import mittag_leffler
from fogen.fractional.implicit import ImplicitBackwardEuler, ImplicitFullMemoryTrapezoid, NewtonStall
from fogen.fractional.product_integration import FullMemoryPECE
from fogen.fractional.stability import grows, pece_limit_closed_form
from fogen.fractional.weights import rectangle_weights
from support.helpers import ROOT, nonlinear_jacobian, nonlinear_rhs, run

FOGEN = [sys.executable, "-m", "fogen"]


def linear(lam):
    """f and df/dy of D^a y = -lam y."""
    return (lambda t, y: -lam * y), (lambda t, y: np.array([[-lam]]))


def test_rectangle_weights_sum_to_the_integral_of_the_kernel():
    # sum_{k < n} b_k = h^a n^a / Gamma(1 + a) = I^a 1 at t = n h (telescoping, exact)
    for alpha in (0.3, 0.95, 1.0):
        b = rectangle_weights(alpha, 0.01, 1000)
        assert np.sum(b[:1000]) == pytest.approx((0.01 * 1000) ** alpha / math.gamma(1 + alpha), rel=1e-13)
        assert np.all(np.diff(b) < 0) if alpha < 1 else np.allclose(b, 0.01)


@pytest.mark.parametrize("rule, order", [(ImplicitBackwardEuler, lambda a: 1.0),
                                         (ImplicitFullMemoryTrapezoid, lambda a: 1.0 + a)])
@pytest.mark.parametrize("alpha", [0.6, 0.95])
def test_order_on_mittag_leffler(rule, order, alpha):
    """D^a y = -y, y = E_a(-t^a): the error at t = 2 falls like h (backward Euler) and
    h^(1+a) (product trapezoid)."""
    exact = float(mittag_leffler(-(2.0 ** alpha), alpha, 1.0))
    errs = []
    for n in (40, 80, 160, 320):
        F, J = linear(1.0)
        res = rule(alpha, 1.0 / n).solve(F, 1.0, 2 * n, jacobian=J)
        assert math.isclose(res.t[-1], 2.0)
        errs.append(abs(res.y[-1, 0] - exact))
    p = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(p - order(alpha)) <= 0.12), p


@pytest.mark.parametrize("alpha", [0.7, 0.95])
def test_agrees_with_the_explicit_full_memory_solver(alpha):
    """Where the explicit PECE is stable, both rules converge to its solution: the
    trapezoid differs from it by the predictor defect (order >= 1 + a), backward Euler
    by its own O(h) error."""
    diffs = {ImplicitFullMemoryTrapezoid: [], ImplicitBackwardEuler: []}
    for n in (25, 50, 100, 200):
        h = 1.0 / n
        ref = FullMemoryPECE(alpha, h).solve(nonlinear_rhs, [0.5, -0.5], 4 * n)
        for rule in diffs:
            res = rule(alpha, h).solve(nonlinear_rhs, [0.5, -0.5], 4 * n, jacobian=nonlinear_jacobian)
            assert np.allclose(res.t, ref.t, rtol=1e-14, atol=0.0)
            diffs[rule].append(np.max(np.abs(res.y - ref.y)))
    for rule, want in ((ImplicitFullMemoryTrapezoid, 1.0 + alpha), (ImplicitBackwardEuler, 1.0)):
        p = np.log2(np.array(diffs[rule][:-1]) / np.array(diffs[rule][1:]))
        assert np.all(p >= want - 0.15), (rule, p)
    assert diffs[ImplicitFullMemoryTrapezoid][-1] < 1e-4 and diffs[ImplicitBackwardEuler][-1] < 2e-2


@pytest.mark.parametrize("alpha", [0.5, 0.95])
def test_stable_where_the_explicit_solver_grows(alpha):
    """lambda h^a = 100 lambda*_PECE: the explicit PECE grows; backward Euler decays
    monotonically and follows E_a(-lambda t^a) to a relative 1e-2 in the tail."""
    h, n = 0.01, 1000
    lam = 100.0 * pece_limit_closed_form(alpha) / h ** alpha
    with np.errstate(over="ignore", invalid="ignore"):
        ye = FullMemoryPECE(alpha, h).solve(lambda t, y: -lam * y, 1.0, 400).y
    assert grows(ye).all()
    F, J = linear(lam)
    res = ImplicitBackwardEuler(alpha, h).solve(F, 1.0, n, jacobian=J)
    y = res.y[:, 0]
    assert np.all(y > 0) and np.all(np.diff(y) <= 0)
    tail = res.t >= 0.5 * res.t[-1]
    exact = mittag_leffler(-lam * res.t[tail] ** alpha, alpha, 1.0)
    assert np.max(np.abs(y[tail] / exact - 1.0)) < 1e-2


def test_backward_euler_damps_what_the_trapezoid_alternates():
    """alpha = 1, lambda h = 1e4: backward Euler's amplification 1/(1 + lambda h) -> 0,
    the trapezoid's (1 - lambda h/2)/(1 + lambda h/2) -> -1 (A- but not L-stable)."""
    lam, h, n = 1e6, 0.01, 20
    F, J = linear(lam)
    be = ImplicitBackwardEuler(1.0, h).solve(F, 1.0, n, jacobian=J).y[:, 0]
    tr = ImplicitFullMemoryTrapezoid(1.0, h).solve(F, 1.0, n, jacobian=J).y[:, 0]
    # (the history sum y0 + h sum f_j cancels to rounding of y0 once y < 1e-16)
    assert np.allclose(be, (1.0 / (1.0 + lam * h)) ** np.arange(n + 1), rtol=1e-9, atol=1e-15)
    R = (1 - lam * h / 2) / (1 + lam * h / 2)
    assert np.allclose(tr, R ** np.arange(n + 1), rtol=1e-9, atol=0)
    assert abs(tr[-1]) > 0.99 and abs(be[1]) < 1e-3


def test_algebraic_unknown_is_solved_with_the_state():
    """D^a y = -y + a, 0 = a - sin(t) - y/2 (index 1): the same solution as the ODE
    D^a y = -y/2 + sin(t) solved directly, and H = 0 at every node."""
    def fj(q, t, y, a):
        return (-y + a, a - np.sin(t) - 0.5 * y, np.array([[-1.0, 1.0]]), np.array([[-0.5, 1.0]]))

    euler = ImplicitBackwardEuler(0.8, 0.01)
    res = euler.solve_dae(fj, [1.0], 300, a0=[0.5])
    ref = euler.solve(lambda t, y: -0.5 * y + np.sin(t), [1.0], 300, jacobian=lambda t, y: np.array([[-0.5]]))
    np.testing.assert_allclose(res.Y, ref.y, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(res.A[1:, 0], np.sin(res.t[1:]) + 0.5 * res.Y[1:, 0], rtol=0, atol=1e-12)


def test_newton_stall_ends_the_run():
    # y = C + w (y^2 + b) has no real root once C + w b > 1/(4 w)
    def fj(q, t, y, a):
        return y ** 2 + 1e3, np.zeros(0), np.array([[2.0 * y[0]]]), np.zeros((0, 1))

    res = ImplicitBackwardEuler(0.9, 0.1).solve_dae(fj, [1.0], 10)
    assert isinstance(res.stall, NewtonStall) and len(res.t) < 11
    with pytest.raises(NewtonStall):                        # solve() of the same ODE raises it
        ImplicitBackwardEuler(0.9, 0.1).solve(lambda t, y: y ** 2 + 1e3, [1.0], 10,
                                              jacobian=lambda t, y: np.array([[2.0 * y[0]]]))


# --- the joint closed loop ------------------------------------------------------------------

def _layer_build(h):
    """The paper's tracking example with eps >= 0.466 (the auto layer's floor at D_max = 20):
    a loop the explicit PECE integrates stably at these steps."""
    import sympy as sp

    import fogen
    from fogen.frontend.spec import load_spec, simulation_overrides

    spec = simulation_overrides(load_spec(ROOT / "examples" / "paper_second_order_tracking.yaml"),
                                t_end=sp.Integer(4), h=h, extra={"design.eps_min": sp.Rational(466, 1000)})
    return fogen.build(spec)


def _at(res, t):
    """Rows of res at the times t (multiples of h)."""
    idx = np.searchsorted(res.t, t - 1e-9)
    assert np.allclose(res.t[idx], t, atol=1e-9)
    return res.data[idx]


def test_joint_implicit_agrees_with_the_emitted_pece():
    """Where the explicit PECE is stable, both implicit rules converge to the emitted C's
    joint solution as h shrinks: the differences on [1, 4] s fall with h (the trapezoid
    by the predictor defect, backward Euler by its own O(h)), the trapezoid's smaller."""
    import sympy as sp

    from fogen.simulation.simulate import simulate

    diffs = {"implicit-trapezoid": [], "implicit": []}
    for h in (sp.Rational(1, 100), sp.Rational(1, 200)):
        b = _layer_build(h)
        pece = simulate(b.derivation, b.code, mode="joint", progress=False)
        t = np.arange(1, 4 * 100 + 1) * 0.01
        t = t[t >= 1.0]
        cols = [pece.columns.index(c) for c in ("x1", "x2", "u", "D")]
        ref = _at(pece, t)[:, cols]
        for solver in diffs:
            res = simulate(b.derivation, b.code, mode="joint", solver=solver, progress=False)
            assert res.stopped is None and res.solver_id == solver
            diffs[solver].append(np.max(np.abs(_at(res, t)[:, cols] - ref), axis=0) / np.max(np.abs(ref), axis=0))
    for solver, (coarse, fine) in diffs.items():
        assert np.all(fine < coarse / 1.8), (solver, coarse, fine)
    assert np.all(diffs["implicit-trapezoid"][1] < diffs["implicit"][1])
    assert np.all(diffs["implicit-trapezoid"][1] < 5e-3)


def test_joint_implicit_u_is_the_control_law_at_the_logged_state(tmp_path):
    """sg(z_n, eps) is an unknown of the solve: at every node it equals sg of the logged z_n,
    so u is the build's control_law at the logged state (the paper's eps = exp(-t), down to
    eps = e^-10 where sg is steep), and the sidecar records mode, h and solver."""
    import sympy as sp

    import fogen
    from fogen.frontend.spec import load_spec, simulation_overrides
    from fogen.simulation.simulate import read_csv, simulate, sidecar_path, write_csv

    b = fogen.build(simulation_overrides(load_spec(ROOT / "examples" / "paper_second_order_tracking.yaml"),
                                         t_end=sp.Integer(10)))
    res = simulate(b.derivation, b.code, mode="joint", solver="implicit", progress=False)
    assert res.stopped is None
    law = next(f for f in b.code.functions if f.name == "control_law").function
    est = res.data[:, res.columns.index("theta_v1_1"):]
    x = res.data[:, [res.columns.index("x1"), res.columns.index("x2")]]
    out = law.map(len(res.t))(res.t[None, :], x.T, res.column("r")[None, :], res.column("dr")[None, :], est.T)
    u = np.array(out[0]).ravel()
    np.testing.assert_allclose(res.column("u"), u, rtol=1e-8, atol=1e-9)
    path = write_csv(res, tmp_path / "r.csv")
    side = json.loads(sidecar_path(path).read_text())
    assert (side["mode"], side["h"], side["solver_id"]) == ("joint", 0.01, "implicit")
    assert "backward Euler" in side["solver"]
    assert read_csv(path)[1].shape == res.data.shape


def test_cli_solver_option(tmp_path):
    spec = str(ROOT / "examples" / "paper_second_order_tracking.yaml")
    r = run([*FOGEN, "simulate", spec, "--solver", "implicit", "-o", str(tmp_path / "a")])
    assert r.returncode == 2 and "--mode joint" in r.stderr and not (tmp_path / "a").exists()
    r = run([*FOGEN, "simulate", spec, "--mode", "joint", "--solver", "implicit-trapezoid", "--t-end", "1",
             "--json", "--no-plots", "-o", str(tmp_path / "b")])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["mode"] == "joint" and out["solver_id"] == "implicit-trapezoid"


def test_joint_implicit_keeps_d_hat_within_d_max():
    """preset: sampled (boundary layer and the D_max projection): the free law solved by
    Newton, D_hat clamped through the history as the C drivers do; the run completes with
    0 <= D_hat <= D_max at every node, D_hat reaches the bound, and the implicit and the
    emitted PECE solution of this (explicitly stable) loop agree."""
    import fogen
    from fogen.simulation.metrics import last_quarter, max_abs
    from fogen.simulation.simulate import simulate

    b = fogen.build(ROOT / "examples" / "paper_second_order_sampled.yaml")
    imp = simulate(b.derivation, b.code, mode="joint", solver="implicit", t_end=30.0, progress=False)
    pece = simulate(b.derivation, b.code, mode="joint", t_end=30.0, progress=False)
    assert imp.stopped is None and pece.stopped is None
    D = imp.column("D")
    d_max = float(b.derivation.model.D_max)
    assert np.all((D >= 0.0) & (D <= d_max)) and np.max(D) == d_max
    lq_i, lq_p = last_quarter(imp.t), last_quarter(pece.t)
    assert max_abs(imp.column("z1"), lq_i) == pytest.approx(max_abs(pece.column("z1"), lq_p), rel=0.05)
    assert imp.column("D")[-1] == pytest.approx(pece.column("D")[-1], rel=1e-3)       # first order: O(h)

"""Closed-loop simulation through the emitted C, against the Python twin of
the integrator and a full-memory reference, plus the CSV and divergence
contract."""

import numpy as np
import pytest

from support.helpers import EXAMPLES
from fogen.design.derive import derive
from fogen.codegen.emit import emit
from fogen.fractional.fixed_memory import FixedMemoryIntegrator, design_scheme
from fogen.fractional.product_integration import solve_full_memory
from fogen.design.model import build_model
from fogen.fractional.caputo import reference_signal, signal_function
from fogen.simulation.simulate import read_csv, simulate, write_csv
from fogen.frontend.spec import load_spec, simulation_overrides



def _setup(example, t_end, **overrides):
    spec = simulation_overrides(load_spec(str(EXAMPLES / example)), t_end=t_end, extra=overrides)
    ctrl = derive(build_model(spec))
    return spec, ctrl, emit(ctrl)


def _python_rhs(ctrl, code, sim):
    """F(t, X) of the closed loop from the CasADi graphs (not the C)."""
    m = ctrl.model
    fns = {f.name: f.function for f in code.functions}
    ref, dist = reference_signal(sim.r, m.alpha), signal_function(sim.d)
    theta = np.array([float(v) for vec in sim.theta for v in vec])

    def F(t, X):
        ta = np.array([t])
        r, dr, d = ref.value(ta)[0], ref.caputo(ta)[0], dist(ta)[0]
        x, est = X[:m.n], X[m.n:]
        u, dest = fns["control_law"](t, x, r, dr, est)
        (dx,) = [fns["plant_rhs"](t, x, float(u), theta, d)]
        return np.concatenate([np.array(dx).ravel(), np.array(dest).ravel()])

    return F


@pytest.mark.parametrize("example", ["paper_second_order_tracking.yaml", "chua_hartley.yaml"])
def test_c_closed_loop_equals_python_twin(example):
    spec, ctrl, code = _setup(example, 2.0)
    m = ctrl.model
    res = simulate(ctrl, code, t_end=2.0, progress=False)
    assert res.stopped is None
    F = _python_rhs(ctrl, code, spec.simulation)
    X0 = np.concatenate([res.data[0, 1:1 + m.n], res.data[0, -m.n_est:]])
    scheme = design_scheme(m.alpha, m.h, m.horizon, m.tol, graded_startup=True)
    twin = FixedMemoryIntegrator(scheme, X0, F(0.0, X0), graded_startup=True)
    rows = res.data
    for k in range(1, len(rows)):
        t = twin.next_time()
        assert t == pytest.approx(rows[k, 0], rel=1e-13, abs=1e-15)
        y = twin.correct(F(t, twin.predict()))
        twin.commit(y, F(t, y))
        got = np.concatenate([rows[k, 1:1 + m.n], rows[k, -m.n_est:]])
        np.testing.assert_allclose(got, y, rtol=1e-9, atol=1e-11)


def test_c_closed_loop_close_to_full_memory():
    spec, ctrl, code = _setup("chua_hartley.yaml", 1.0)
    m = ctrl.model
    res = simulate(ctrl, code, t_end=1.0, progress=False)
    F = _python_rhs(ctrl, code, spec.simulation)
    X0 = np.concatenate([res.data[0, 1:1 + m.n], res.data[0, -m.n_est:]])
    scheme = design_scheme(m.alpha, m.h, m.horizon, m.tol, graded_startup=True)
    t, Y = solve_full_memory(float(m.alpha), F, X0, m.h, int(round(1.0 / m.h)),
                             tau=np.array(scheme.startup(True).tau))
    assert len(t) == len(res.data)
    np.testing.assert_allclose(res.data[:, 0], t, rtol=1e-12, atol=1e-14)
    got = np.concatenate([res.data[:, 1:1 + m.n], res.data[:, -m.n_est:]], axis=1)
    assert np.max(np.abs(got - Y)) <= 1e-8 * max(1.0, np.max(np.abs(Y)))


def test_csv_columns_and_round_trip(tmp_path):
    spec, ctrl, code = _setup("paper_second_order.yaml", 0.5)
    res = simulate(ctrl, code, t_end=0.5, progress=False)
    path = write_csv(res, tmp_path / "run.csv")
    header, data = read_csv(path)
    n = ctrl.model.n
    expected = (["t", "x1", "x2", "u", "r", "dr", "d", "z1", "z2", "alpha1"]
                + [s.name for s in ctrl.model.estimates])
    assert header == expected
    np.testing.assert_array_equal(data, res.data)
    # z1 = x1 - r in every row; d is the spec's disturbance at t
    np.testing.assert_allclose(res.column("z1"), res.column("x1") - res.column("r"), atol=1e-14)
    t = res.t
    np.testing.assert_allclose(res.column("d"), np.sin(t) + np.cos(t) + 2.0 * (t >= 15), atol=1e-14)
    assert n == 2


def test_uncontrolled_divergence_stops_with_a_message():
    spec, ctrl, code = _setup("paper_second_order.yaml", 40.0)
    res = simulate(ctrl, code, t_end=40.0, uncontrolled=True, progress=False)
    assert res.stopped and "at t = " in res.stopped and ("x1" in res.stopped or "x2" in res.stopped)
    assert np.all(res.column("u") == 0.0)
    assert res.t[-1] < 40.0 and len(res.data) > 10
    assert np.all(np.isfinite(res.data[:-1]))


def test_uncontrolled_chua_hartley_is_chaotic():
    """Two uncontrolled runs from initial states 1e-8 apart separate by more
    than 1 within 100 s while both stay bounded (a property of the plant the
    integrator must reproduce)."""
    spec, ctrl, code = _setup("chua_hartley.yaml", 100.0)
    x0 = spec.simulation.x0
    _, ctrl_b, code_b = _setup("chua_hartley.yaml", 100.0,
                               **{"simulation.x0": [x0[0] + type(x0[0])(1, 10**8), *x0[1:]]})
    a = simulate(ctrl, code, t_end=100.0, uncontrolled=True, progress=False)
    b = simulate(ctrl_b, code_b, t_end=100.0, uncontrolled=True, progress=False)
    xa, xb = a.data[:, 1:4], b.data[:, 1:4]
    assert a.stopped is None and b.stopped is None
    assert np.max(np.abs(xa)) < 100 and np.max(np.abs(xb)) < 100
    assert np.max(np.abs(xa[0] - xb[0])) == pytest.approx(1e-8, rel=1e-6)
    assert np.max(np.linalg.norm(xa - xb, axis=1)) > 1.0

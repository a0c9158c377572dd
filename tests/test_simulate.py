"""Closed-loop simulation through the emitted C, against the Python twin of
the integrator and a full-memory reference, plus the CSV and divergence
contract."""

import json

import numpy as np
import pytest

from support.helpers import EXAMPLES
from support.zoh_twin import reference, zoh_loop
from fogen.codegen.binding import bind
from fogen.toolchain.cbuild import compile_shared, load
from fogen.design.derive import derive
from fogen.codegen.emit import emit
from fogen.fractional.fixed_memory import FixedMemoryIntegrator, design_scheme
from fogen.fractional.product_integration import FullMemoryPECE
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
    ref = FullMemoryPECE(float(m.alpha), m.h, tau=scheme.startup(True).tau).solve(F, X0, int(round(1.0 / m.h)))
    t, Y = ref.t, ref.y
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


# --------------------------------------------------------------------------
# the sampled driver: what ships


def test_sampled_u_is_held_between_samples(tmp_path):
    spec, ctrl, code = _setup("paper_second_order_tracking.yaml", 0.5)
    S = code.manifest.substeps
    res = simulate(ctrl, code, t_end=0.5, progress=False, mode="sampled")
    path = write_csv(res, tmp_path / "run.csv")
    header, data = read_csv(path)
    assert header == res.columns                     # today's columns
    u, t = data[:, header.index("u")], data[:, 0]
    h = ctrl.model.h
    assert len(t) == 50 * S + 1 and np.allclose(t, np.arange(len(t)) * h / S, rtol=1e-12, atol=1e-15)
    changes = np.flatnonzero(np.diff(u) != 0.0) + 1  # rows where u differs from the row before
    assert len(changes) > 40 and np.all(changes % S == 0)     # only at samples, and at most of them
    side = json.loads((tmp_path / "run.csv.json").read_text())
    assert side["mode"] == "sampled" and side["substeps"] == S and side["h"] == h
    assert side["plant_step"] == pytest.approx(h / S) and "zero-order hold" in side["solver"]
    np.testing.assert_allclose(res.column("z1"), res.column("x1") - res.column("r"), atol=1e-14)


@pytest.mark.parametrize("example", ["paper_second_order_tracking.yaml", "chua_hartley.yaml"])
def test_sampled_equals_python_zoh_twin(example):
    """The C sampled driver against a Python ZOH loop: the plant by the Python twin of the
    integrator (step h / substeps, plain start, the mean of f before and after the jump
    of u at a sample node) with f from the CasADi graph, the controller by <name>_step."""
    spec, ctrl, code = _setup(example, 1.0)
    m = ctrl.model
    res = simulate(ctrl, code, t_end=1.0, progress=False, mode="sampled")
    assert res.stopped is None
    lib = bind(load(compile_shared(code.files, f"{m.name}.c")), code.manifest)
    c = lib.struct("ctrl")
    ref = reference(ctrl)

    def step(k, t, x):
        out = lib.as_array([0.0])
        assert lib.step(c, t, lib.as_array(x), *ref(t), out) == 0
        return float(out[0])

    assert lib.init(c, m.h, lib.as_array([float(v) for v in m.simulation.est0])) == 0
    rows = zoh_loop(ctrl, code, len(res.data), step)
    got = np.column_stack([res.t, res.column("u"), *(res.column(f"x{i}") for i in range(1, m.n + 1))])
    np.testing.assert_allclose(got[:, 0], rows[:, 0], rtol=1e-13, atol=1e-15)
    scale = np.max(np.abs(rows[:, 1:]), axis=0)
    assert np.max(np.abs(got[:, 1:] - rows[:, 1:]) / scale) <= 1e-9


# Measured (paper_second_order_tracking, t <= 1 s, h = 0.01): error at the samples against
# M = 128, M = 4 / 8 / 16: x1 2.7e-6 / 8.3e-7 / 2.5e-7, x2 3.1e-5 / 8.9e-6 / 2.5e-6, u 8.4e-4 /
# 2.2e-4 / 5.7e-5: observed orders 1.71, 1.77 (x1), 1.80, 1.83 (x2), 1.96, 1.92 (u), rising toward
# the 1 + alpha = 1.95 of product-trapezoidal PECE on the (t - t_k)^alpha-type solution each jump
# of u starts. Entering the jump node with f(t_k^-) alone (no mean) gives order 1.0-1.2.
SAMPLED_MIN_ORDER = 1.6


def test_sampled_plant_converges_at_the_schemes_order():
    """The plant on h / M with the controller in the loop: the error against a fine
    (M = 128) reference at the sample times falls like M^-p, p near the scheme's order
    (second order, not the first order a one-sided f at the jumps of u would give)."""
    spec = simulation_overrides(load_spec(str(EXAMPLES / "paper_second_order_tracking.yaml")), t_end=1.0)
    ctrl = derive(build_model(spec))
    runs = {S: simulate(ctrl, emit(ctrl, substeps=S), t_end=1.0, progress=False, mode="sampled")
            for S in (4, 8, 16, 128)}
    at_samples = {S: r.data[::S] for S, r in runs.items()}
    cols = [runs[128].columns.index(c) for c in ("x1", "x2", "u")]
    errs = np.array([np.max(np.abs(at_samples[S][:, cols] - at_samples[128][:, cols]), axis=0) for S in (4, 8, 16)])
    orders = np.log2(errs[:-1] / errs[1:])
    print(f"\nerrors vs M = 128 (x1, x2, u): {errs.tolist()}, observed orders {orders.round(2).tolist()}")
    assert np.all(orders >= SAMPLED_MIN_ORDER), orders


def test_sampled_mode_through_the_cli(tmp_path):
    from fogen.cli import main

    out = tmp_path / "out"
    assert main(["simulate", str(EXAMPLES / "paper_second_order.yaml"), "-o", str(out), "--t-end", "0.2",
                 "--no-plots", "--substeps", "4", "--log", "nodes"]) == 0
    side = json.loads((out / "paper_second_order.csv.json").read_text())
    assert side["mode"] == "sampled" and side["substeps"] == 4 and side["rows"] == 20 * 4 + 1
    assert side["logged"] == "nodes"
    nodes = read_csv(out / "paper_second_order.csv")[1]
    # the default: one row per sample, the same rows as the node log at t = k h
    assert main(["simulate", str(EXAMPLES / "paper_second_order.yaml"), "-o", str(out), "--t-end", "0.2",
                 "--no-plots", "--substeps", "4"]) == 0
    side = json.loads((out / "paper_second_order.csv.json").read_text())
    assert side["rows"] == 20 + 1 and side["logged"] == "samples"
    samples = read_csv(out / "paper_second_order.csv")[1]
    np.testing.assert_array_equal(samples, nodes[::4])
    assert main(["simulate", str(EXAMPLES / "paper_second_order.yaml"), "-o", str(out), "--t-end", "0.2",
                 "--no-plots", "--mode", "joint"]) == 0
    side = json.loads((out / "paper_second_order.csv.json").read_text())
    assert side["mode"] == "joint" and side["substeps"] is None


def test_sampled_uncontrolled_divergence_stops_with_a_message():
    spec, ctrl, code = _setup("paper_second_order.yaml", 40.0)
    res = simulate(ctrl, code, t_end=40.0, uncontrolled=True, progress=False, mode="sampled")
    assert res.stopped and "at t = " in res.stopped and ("x1" in res.stopped or "x2" in res.stopped)
    assert np.all(res.column("u") == 0.0) and np.all(res.status == 0)
    assert res.t[-1] < 40.0 and len(res.data) > 10
    assert np.all(np.isfinite(res.data[:-1]))
    est = res.data[:, -ctrl.model.n_est:]
    assert np.all(est == est[0])                   # no controller: the estimates stay put


def test_refused_samples_make_the_run_exit_3(tmp_path, capsys):
    """A run whose <name>_step returns ERR_* (here ERR_NONFINITE at every sample after the first:
    an e-modification rate of 1e300, which the reader cannot bound) is not "ok": exit 3, status
    step_error in --json and in the sidecar, the count and first time in the summary line. It used
    to say `status ok`, exit 0."""
    from fogen.cli import main

    spec = tmp_path / "leaky.yaml"
    spec.write_text((EXAMPLES / "paper_second_order.yaml").read_text().replace(
        "  a: 1 ", "  leakage: {sigma_theta: 1e300, kind: e}\n  a: 1 ", 1))
    out = tmp_path / "out"
    code = main(["simulate", str(spec), "-o", str(out), "--t-end", "0.5", "--no-plots", "-q", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 3 and summary["exit_code"] == 3 and summary["status"] == "step_error"
    assert summary["stopped"] is None and summary["step_errors"] == {"ERR_NONFINITE": {"samples": 50, "first_t": 0.01}}
    side = json.loads((out / "paper_second_order.csv.json").read_text())
    assert side["status"] == "step_error" and side["step_errors"]["ERR_NONFINITE"]["samples"] == 50
    assert main(["simulate", str(spec), "-o", str(out), "--t-end", "0.5", "--no-plots", "-q"]) == 3
    assert "STEP ERRORS: paper_second_order_step returned ERR_NONFINITE at 50 samples from t = 0.01" in \
        capsys.readouterr().out
    assert main(["simulate", str(EXAMPLES / "paper_second_order.yaml"), "-o", str(out), "--t-end", "0.5",
                 "--no-plots", "-q"]) == 0
    assert json.loads((out / "paper_second_order.csv.json").read_text())["status"] == "ok"


def test_every_log_format_holds_the_same_doubles(tmp_path, monkeypatch):
    """--format csv | npz | parquet: the same columns and bit-identical values read back; the npz
    bytes depend on the run only (two writes, equal bytes); the sidecar is beside each."""
    from fogen.cli import main
    from fogen.core.errors import FogenError
    from fogen.simulation.outputs import read_log, write_log

    _, ctrl, code = _setup("paper_second_order.yaml", 0.5)
    res = simulate(ctrl, code, t_end=0.5, progress=False)
    tables = {fmt: write_log(res, tmp_path / f"run.{fmt}", fmt) for fmt in ("csv", "npz", "parquet")}
    for fmt, path in tables.items():
        columns, data = read_log(path)
        assert columns == res.columns, fmt
        assert data.dtype == np.float64 and data.tobytes() == np.ascontiguousarray(res.data).tobytes(), fmt
        assert json.loads((tmp_path / f"run.{fmt}.json").read_text()) == json.loads(json.dumps(res.sidecar()))
    first = tables["npz"].read_bytes()
    assert write_log(res, tmp_path / "again.npz", "npz").read_bytes() == first
    with np.load(tables["npz"]) as z:                    # what a numpy user types
        assert list(z["columns"]) == res.columns
    with pytest.raises(FogenError, match="unknown log format"):
        write_log(res, tmp_path / "run.txt", "txt")
    # the CLI: <name>.npz and the summary names it; no pyarrow: a one-line error before any work
    out = tmp_path / "cli"
    assert main(["simulate", str(EXAMPLES / "paper_second_order.yaml"), "-o", str(out), "--t-end", "0.2",
                 "--no-plots", "--format", "npz"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["paper_second_order.npz", "paper_second_order.npz.json"]
    monkeypatch.setitem(__import__("sys").modules, "pyarrow.parquet", None)
    assert main(["simulate", str(EXAMPLES / "paper_second_order.yaml"), "-o", str(tmp_path / "none"),
                 "--t-end", "0.2", "--no-plots", "--format", "parquet"]) == 2
    assert not (tmp_path / "none" / "paper_second_order.parquet").exists()

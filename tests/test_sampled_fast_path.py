"""The sampled driver (fogen/simulation/sampled.py, issue 21 item 2) against the per-chunk
Python loop it replaced (tests/support/sampled_reference.py, the driver of commit d71b9d7):
the same result, bit for bit (array_equal, NaN where NaN), field by field, on the paths that
differ between the two: the one C call per run, the samples-only buffer, the cached grid and
signals, z_i and alpha_i through the block-mapped `errors` graph (its padded last block), a
stop in the middle of a call, refused samples, noise, actuator limits, runtime gains, n = 1.
Timing is benchmarks/bench_sampled_run.py's, never asserted here."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp

from fogen.codegen.emit import emit
from fogen.core.symbols import TIME
from fogen.design.derive import derive
from fogen.design.model import build_model
from fogen.frontend.schema import NoiseSpec
from fogen.frontend.spec import parse_spec
from fogen.simulation import sampled
from fogen.simulation.simulate import SimulationResult, gain_vector, simulate
from support.helpers import EXAMPLES
from support.sampled_reference import run_sampled_reference

R = sp.Rational
SAMPLED = (EXAMPLES / "paper_second_order_sampled.yaml").read_text()
PAPER = (EXAMPLES / "paper_second_order.yaml").read_text()
FIRST = (EXAMPLES / "first_order.yaml").read_text()


def _build(text: str, name: str = "spec.yaml"):
    ctrl = derive(build_model(parse_spec(text, name)))
    return ctrl, emit(ctrl)


@pytest.fixture(scope="module")
def ex1():
    return _build(SAMPLED.replace("  t_end: 40 ", "  t_end: 3 ", 1), "ex1.yaml")


def assert_same(new: SimulationResult, old: SimulationResult) -> None:
    """Every field but the wall time equal: arrays bit for bit (NaN where NaN)."""
    for f in dataclasses.fields(SimulationResult):
        if f.name == "wall_time":
            continue
        a, b = getattr(new, f.name), getattr(old, f.name)
        if isinstance(b, np.ndarray) or isinstance(a, np.ndarray):
            assert a is not None and b is not None, f.name
            assert a.shape == b.shape and a.dtype == b.dtype, f.name
            assert np.array_equal(a, b, equal_nan=True), f"{f.name}: max |diff| {np.nanmax(np.abs(a - b))}"
        else:
            assert a == b, f.name


def both(loop, t_end: float, uncontrolled: bool = False, samples_only: bool = False, on_target: bool = False,
         plant=None, gains=None):
    ctrl, code = loop
    if plant is not None:
        ctrl = dataclasses.replace(ctrl, model=dataclasses.replace(ctrl.model, simulation=plant))
    g = gain_vector(code, gains)
    args = (ctrl, code, t_end, uncontrolled, False, g, samples_only, on_target)
    new, old = sampled.run_sampled(*args), run_sampled_reference(*args)
    assert_same(new, old)
    again = sampled.run_sampled(*args)          # warm: the caches give the same run again
    assert_same(again, old)
    return new


@pytest.mark.parametrize("samples_only", [False, True])
@pytest.mark.parametrize("on_target", [False, True])
def test_example_1(ex1, samples_only, on_target):
    res = both(ex1, 3.0, samples_only=samples_only, on_target=on_target)
    assert res.stopped is None and res.t[-1] == pytest.approx(3.0)
    assert len(res.data) == (301 if samples_only else 3001)


def test_simulate_runs_the_new_driver(ex1):
    ctrl, code = ex1
    for samples_only in (False, True):
        res = simulate(ctrl, code, t_end=1.0, mode="sampled", progress=False, samples_only=samples_only)
        assert_same(res, dataclasses.replace(run_sampled_reference(ctrl, code, 1.0, False, False, None,
                                                                   samples_only), warnings=res.warnings))


def test_a_build_from_the_emitted_code_cache(ex1):
    """simulate(Build): the build's emitted files (cached: no derivation, no CasADi functions,
    the run graphs deserialized) give the run the fresh EmittedCode gives, bit for bit."""
    from types import SimpleNamespace

    import fogen

    spec = parse_spec(SAMPLED.replace("  t_end: 40 ", "  t_end: 3 ", 1), "ex1.yaml")
    fogen.build(spec)                                   # into the emitted-code cache
    b = fogen.build(spec)
    for samples_only in (False, True):
        assert "code" not in b.__dict__ and "derivation" not in b.__dict__       # the cache's files only
        res = simulate(b, t_end=1.0, mode="sampled", progress=False, samples_only=samples_only)
        fresh = run_sampled_reference(ex1[0], ex1[1], 1.0, False, False, None, samples_only)
        assert_same(res, dataclasses.replace(fresh, warnings=res.warnings))
        old = run_sampled_reference(SimpleNamespace(model=b.model), b.emitted, 1.0, False, False, None, samples_only)
        assert_same(res, dataclasses.replace(old, warnings=res.warnings))


@pytest.mark.parametrize("samples_only", [False, True])
def test_divergence_stops_the_run_at_the_same_node(ex1, samples_only):
    res = both(ex1, 40.0, uncontrolled=True, samples_only=samples_only)
    assert res.stopped and "at t = " in res.stopped and res.t[-1] < 40.0


@pytest.mark.parametrize("samples_only", [False, True])
def test_several_calls_a_stop_inside_one_and_a_padded_last_block(ex1, monkeypatch, samples_only):
    """Small buffers: the samples-only buffer and the progress bar's calls hold a few
    samples, the errors graph maps 7 rows (every run ends in a padded block), and the
    uncontrolled run stops in the middle of a call."""

    class Shown(sampled._Progress):
        def __init__(self, total, enabled):
            super().__init__(total, enabled)
            self.enabled = True

        def update(self, t):
            pass

    monkeypatch.setattr(sampled, "SAMPLES_ONLY_BUFFER", 37)
    monkeypatch.setattr(sampled, "PROGRESS_CHUNK", 53)
    monkeypatch.setattr(sampled, "ERRORS_BLOCK", 7)
    monkeypatch.setattr(sampled, "_Progress", Shown)
    both(ex1, 2.0, samples_only=samples_only)
    res = both(ex1, 40.0, uncontrolled=True, samples_only=samples_only)
    assert res.stopped


def test_noise_and_quantiser(ex1):
    sim = ex1[0].model.simulation
    for noise in (NoiseSpec(std=(R(1, 100), R(1, 50)), seed=3),
                  NoiseSpec(std=(R(1, 100),) * 2, seed=4, quantum=R(1, 1000)),
                  NoiseSpec(std=(R(0), R(0)), quantum=R(1, 10))):
        for samples_only in (False, True):
            res = both(ex1, 2.0, samples_only=samples_only, plant=dataclasses.replace(sim, noise=noise))
        assert res.sensor is not None


def test_another_plant_of_the_same_build(ex1):
    """A sweep's case: other theta, x0 and r (new expressions: the signals are built again)."""
    sim = ex1[0].model.simulation
    other = dataclasses.replace(sim, theta=tuple(2 * v for v in sim.theta), x0=(R(1, 5), R(0)))
    both(ex1, 2.0, plant=other)
    both(ex1, 2.0, plant=dataclasses.replace(other, r=sp.cos(TIME / 3)), samples_only=True)


def test_refused_samples():
    """ERR_NONFINITE at every sample after the first (an e-modification rate of 1e300): the
    same statuses, counts and notes."""
    loop = _build(PAPER.replace("  a: 1 ", "  leakage: {sigma_theta: 1e300, kind: e}\n  a: 1 ", 1), "leaky.yaml")
    for samples_only in (False, True):
        res = both(loop, 0.5, samples_only=samples_only)
        assert res.step_errors == {"ERR_NONFINITE": (50, 0.01)} and res.notes


def test_actuator_limits_and_runtime_gains():
    text = SAMPLED.replace("\nsimulation:\n", "\nactuator:\n  u_max: 2\n  rate_max: 50\nsimulation:\n", 1)
    text = text.replace("\ndesign:\n", "\ndesign:\n  runtime_gains: true\n", 1).replace("  t_end: 40 ", "  t_end: 2 ")
    loop = _build(text, "ex1_actuator.yaml")
    assert loop[1].manifest.gains
    res = both(loop, 2.0)
    assert np.abs(res.column("u")).max() == pytest.approx(2.0)
    slot = loop[1].manifest.gains[0]
    both(loop, 2.0, samples_only=True, gains={slot.name: 1.5 * slot.default})


def test_first_order():
    """n = 1: no alpha_i columns."""
    res = both(_build(FIRST, "first.yaml"), 2.0)
    assert not any(c.startswith("alpha") for c in res.columns)


@pytest.mark.parametrize("sparse", [False, True])
def test_errors_graph_in_blocks_and_sparse_results(monkeypatch, sparse):
    """sampled.errors against the map called as before (the reference's _errors) on
    a small graph: in blocks with a padded last one, NaN rows included, and with a
    structurally zero result entry (a sparse result: the map called as before)."""
    from types import SimpleNamespace

    import casadi as ca

    from fogen.codegen.pipeline import RunGraph
    from support.sampled_reference import _errors

    x, r, dr, est, gains = ca.SX.sym("x", 2), ca.SX.sym("r"), ca.SX.sym("dr"), ca.SX.sym("est", 3), ca.SX.sym("g", 2)
    z = ca.vertcat(x[0] - r, ca.SX(1, 1) if sparse else x[1] * est[0] - dr * gains[1])
    alpha = ca.sin(x[0]) * gains[0] + est[2] / (1 + x[1] ** 2)
    fn = ca.Function("errors", [x, r, dr, est, gains], [z, alpha])
    assert fn.sparsity_out(0).is_dense() is not sparse
    code = SimpleNamespace(manifest=SimpleNamespace(name="fake"), graphs={
        "errors": RunGraph("errors", ("x", "r", "dr", "est", "gains"), fn.serialize())})
    rng = np.random.default_rng(5)
    rows = 23
    xs, ests = rng.normal(size=(rows, 2)), rng.normal(size=(rows, 3))
    rs, drs = rng.normal(size=rows), rng.normal(size=rows)
    xs[-1, 1] = np.nan
    g = np.array([0.5, 2.0])
    monkeypatch.setattr(sampled, "ERRORS_BLOCK", 5)
    for got, want in zip(sampled.errors(code, xs, rs, drs, ests, 2, g), _errors(code, xs, rs, drs, ests, 2, g)):
        assert got.shape == want.shape and np.array_equal(got, want, equal_nan=True)

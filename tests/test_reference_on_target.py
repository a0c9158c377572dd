"""D^alpha r on the target: the emitted <name>_ref_* (templates/ref.*.j2) against the
Python twin of the differentiator (fogen.fractional.differentiator), the sampled
closed loop with dr = "on-target" (<name>_smp_run_ref) against the same loop fed the
twin's values, and the CLI option --dr."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
import sympy as sp

import fogen.simulation.sampled as sampled_mod
import fogen.simulation.simulate as sim_mod
from fogen.codegen.binding import bind
from fogen.codegen.emit import emit
from fogen.design.derive import derive
from fogen.design.model import build_model
from fogen.fractional.differentiator import FixedMemoryDifferentiator, design_differentiator, l1_full_memory
from fogen.frontend.spec import load_spec, simulation_overrides, with_overrides
from fogen.simulation.simulate import simulate
from fogen.toolchain.cbuild import compile_shared, load
from support.helpers import EXAMPLES, chain_spec, run

COUNTER_MAX = 2 ** 32 - 1        # the uint32_t sample counter of <name>_ref
TRACKING = EXAMPLES / "paper_second_order_tracking.yaml"


def library(code):
    return bind(load(compile_shared(code.files, f"{code.name}.c")), code.manifest)


def twin_of(code) -> FixedMemoryDifferentiator:
    m = code.manifest
    ctrl = next(s for s in m.schemes if s.instance == "ctrl")
    scheme = design_differentiator(m.alpha, m.h, ctrl.horizon, ctrl.tol)
    assert (scheme.K, scheme.M) == (m.sizes["REF_WINDOW"], m.sizes["REF_MODES"])
    return FixedMemoryDifferentiator(scheme, np.float64 if m.history == "double" else np.float32, COUNTER_MAX)


def c_run(lib, samples, ref=None) -> np.ndarray:
    ref = lib.struct("ref") if ref is None else ref
    lib.ref_init(ref, float(samples[0]))
    return np.array([lib.ref_step(ref, float(v)) for v in samples[1:]], dtype=lib.dtype)


def twin_run(twin, samples, dtype) -> np.ndarray:
    twin.init(samples[0])
    return np.array([dtype(twin.step(v)) for v in samples[1:]], dtype=dtype)


@pytest.fixture(scope="module")
def chain_builds(controller_of):
    """(alpha, precision, history) -> emitted code of a chain of order 2."""
    out = {}
    for alpha in (sp.Rational(9, 10), sp.Integer(1)):
        ctrl = controller_of(chain_spec(2, alpha=alpha))
        for precision, history in (("double", "double"), ("float", "float"), ("float", "double")):
            out[(float(alpha), precision, history)] = emit(ctrl, precision, history)
    return out


@pytest.fixture(scope="module")
def controller_of():
    return lambda spec: derive(build_model(spec))


@pytest.mark.parametrize("alpha", [0.9, 1.0])
@pytest.mark.parametrize("precision,history", [("double", "double"), ("float", "float"), ("float", "double")])
def test_ref_step_is_the_twin_bit_for_bit(chain_builds, alpha, precision, history):
    """<name>_ref_step on the samples of a smooth reference with a kink and a jump equals
    FixedMemoryDifferentiator (history type as the build's, output rounded to the scalar
    type) bit for bit, including past the window and with the modes decaying."""
    code = chain_builds[(alpha, precision, history)]
    lib = library(code)
    t = np.arange(3001) * code.manifest.h
    r = np.sin(0.5 * t) + 0.3 * np.maximum(t - 7.0, 0.0) + 0.5 * (t >= 15.0)
    samples = r.astype(lib.dtype)
    got = c_run(lib, samples)
    want = twin_run(twin_of(code), samples.astype(np.float64), lib.dtype.type)
    assert np.array_equal(got.view(np.uint32 if precision == "float" else np.uint64),
                          want.view(np.uint32 if precision == "float" else np.uint64))


def test_ref_step_refuses_a_non_finite_sample_and_keeps_its_memory(chain_builds):
    """A NaN or inf sample comes back as dr (so <name>_step answers ERR_INPUT) and leaves
    ref unchanged: the run continues as if that sample had not been taken."""
    code = chain_builds[(0.9, "double", "double")]
    lib = library(code)
    t = np.arange(400) * code.manifest.h
    r = np.cos(t)
    ref = lib.struct("ref")
    lib.ref_init(ref, float(r[0]))
    got = []
    for k in range(1, len(r)):
        if k in (50, 51, 200):
            bad = math.nan if k != 51 else math.inf
            assert not np.isfinite(lib.ref_step(ref, bad))
        got.append(lib.ref_step(ref, float(r[k])))
    assert np.array_equal(np.array(got), twin_run(twin_of(code), r, np.float64))


def test_ref_step_is_exact_for_a_ramp_up_to_the_kernel_bound(chain_builds):
    """L1 is exact for r linear between samples, so the only error is the kernel
    approximation on lags >= K h: |D - c t^(1-alpha)/Gamma(2-alpha)| <= tol c t^(1-alpha)/Gamma(2-alpha)
    (plus rounding) for r = r0 + c t."""
    code = chain_builds[(0.9, "double", "double")]
    lib = library(code)
    alpha, h, tol = code.manifest.alpha, code.manifest.h, twin_of(code).s.tol
    t = np.arange(20001) * h
    c = 0.7
    ref = lib.struct("ref")
    got = c_run(lib, 2.0 + c * t, ref)
    exact = c * t[1:] ** (1 - alpha) / math.gamma(2 - alpha)
    bound = tol * np.abs(exact) + 64 * np.finfo(float).eps * (1 + np.abs(exact)) * np.sqrt(np.arange(1, t.size))
    assert np.all(np.abs(got - exact) <= bound)
    assert lib.ref_beyond_horizon(ref) == 0          # 200 s, within the validated horizon


def _twin_fed(code, monkeypatch, run_kwargs):
    """The sampled loop in exact mode, with D^alpha r at the samples replaced by the
    twin's values on the same samples of r (what on-target mode must reproduce)."""
    real_signals = sampled_mod.signals      # what the sampled driver takes r, D^alpha r and d from
    lib = library(code)

    class TwinReference:
        def __init__(self, ref):
            self.ref, self.method, self.tolerance = ref, "twin", 0.0

        def value(self, times):
            return self.ref.value(times)

        def caputo(self, times):
            """The twin's D^alpha r of the sample at or before each t (held between samples),
            on the sample times of the C driver (smp_times)."""
            S, h = code.manifest.substeps, code.manifest.h
            n = int(np.floor(float(np.max(times)) / h * (1 + 1e-12)))
            nodes = np.zeros(n * S + 1, dtype=lib.dtype)
            lib.smp_times(len(nodes), nodes)
            sample_times = nodes[::S].astype(np.float64)
            samples = self.ref.value(sample_times).astype(lib.dtype).astype(np.float64)
            dr = np.concatenate([[0.0], twin_run(twin_of(code), samples, np.float64)])
            return dr[np.searchsorted(sample_times, times, side="right") - 1]

    def signals(ctrl):
        ref, dist = real_signals(ctrl)
        return TwinReference(ref), dist

    monkeypatch.setattr(sampled_mod, "signals", signals)
    try:
        return sim_mod.simulate(*run_kwargs[0], **run_kwargs[1])
    finally:
        monkeypatch.setattr(sampled_mod, "signals", real_signals)


@pytest.fixture(scope="module")
def tracking():
    spec = simulation_overrides(load_spec(TRACKING), t_end=6)
    ctrl = derive(build_model(spec))
    return ctrl, emit(ctrl)


def test_on_target_loop_equals_the_loop_fed_by_the_twin(tracking, monkeypatch):
    """simulate(dr="on-target") (C: <name>_smp_run_ref) and the exact-mode loop fed the
    twin's D^alpha r on the same samples agree to 1e-9 in every logged column (both run
    <name>_step on identical inputs, so in fact bit for bit), and the logged dr is the
    twin's, held between samples."""
    ctrl, code = tracking
    target = simulate(ctrl, code, mode="sampled", dr="on-target", progress=False)
    fed = _twin_fed(code, monkeypatch, ((ctrl, code), dict(mode="sampled", progress=False)))
    assert target.stopped is None and fed.stopped is None
    assert target.data.shape == fed.data.shape
    assert np.max(np.abs(target.data - fed.data)) <= 1e-9
    assert np.array_equal(target.data, fed.data)
    assert "on-target" in target.dr_method and "ref_step" in target.dr_method


def test_on_target_dr_is_the_l1_derivative_of_the_samples(tracking):
    """The dr the on-target loop logs at the samples is the full-memory L1 derivative of
    the samples of r up to the kernel approximation: |fixed - full| <= tol/Gamma(1-alpha)
    int_{Kh}^t tau^(-alpha) |r'(t - tau)| dtau <= tol sup|r'| t^(1-alpha)/Gamma(2-alpha)
    (r = sin(t/2): sup|r'| = 1/2), plus rounding; r itself is logged unchanged."""
    ctrl, code = tracking
    exact = simulate(ctrl, code, mode="sampled", dr="exact", progress=False)
    target = simulate(ctrl, code, mode="sampled", dr="on-target", progress=False)
    S, h, alpha = code.manifest.substeps, code.manifest.h, code.manifest.alpha
    tol = twin_of(code).s.tol
    t = target.t[::S]
    full = l1_full_memory(alpha, h, target.column("r")[::S])
    bound = tol * 0.5 * t[1:] ** (1 - alpha) / math.gamma(2 - alpha) + 1e-12
    assert np.all(np.abs(target.column("dr")[S::S] - full) <= bound)
    assert target.column("dr")[0] == 0.0
    assert np.array_equal(exact.column("r"), target.column("r"))
    assert not np.array_equal(exact.column("u"), target.column("u"))


def test_constant_reference_gives_the_exact_run(monkeypatch):
    """r constant: the on-target derivative is 0 at every sample, exactly as the exact
    one, so the two closed loops are identical bit for bit."""
    spec = with_overrides(simulation_overrides(load_spec(TRACKING), t_end=3), {"simulation.r": "0.3"}, "test")
    ctrl = derive(build_model(spec))
    code = emit(ctrl)
    exact = simulate(ctrl, code, mode="sampled", dr="exact", progress=False)
    target = simulate(ctrl, code, mode="sampled", dr="on-target", progress=False)
    assert np.all(target.column("dr") == 0.0)
    assert np.array_equal(exact.data, target.data)


def test_on_target_needs_the_sampled_mode(tracking):
    ctrl, code = tracking
    from fogen.core.errors import FogenError

    with pytest.raises(FogenError, match="sampled"):
        simulate(ctrl, code, mode="joint", dr="on-target", progress=False)
    with pytest.raises(FogenError, match="unknown D\\^alpha r method"):
        simulate(ctrl, code, mode="sampled", dr="numerical", progress=False)


def test_cli_dr_option(tmp_path):
    """fogen simulate --dr on-target writes the run with the on-target method in its
    sidecar; with --mode joint it is bad input: one line, exit 2, nothing written."""
    spec = EXAMPLES / "paper_second_order_tracking.yaml"
    out = tmp_path / "out"
    res = run([sys.executable, "-m", "fogen", "simulate", spec, "--dr", "on-target", "--t-end", "0.5",
               "--no-plots", "-q", "-o", out])
    assert res.returncode == 0, res.stderr
    side = json.loads((out / "paper_second_order_tracking.csv.json").read_text())
    assert side["mode"] == "sampled" and "on-target" in side["dr_method"]
    bad = tmp_path / "bad"
    res = run([sys.executable, "-m", "fogen", "simulate", spec, "--dr", "on-target", "--mode", "joint",
               "-o", bad])
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "--dr on-target" in res.stderr
    assert not bad.exists()


def test_header_documents_dr_and_every_file_states_the_licence(chain_builds):
    """The capsule at the top of the header shows dr from <name>_ref_step and its reset;
    every generated file but the JSON says in its banner that the generated code is the
    user's (not covered by fogen's licence)."""
    code = chain_builds[(0.9, "double", "double")]
    h = code.files["chain2.h"]
    guide = h[:h.index("#include <stdint.h>")]
    for needle in ("static chain2_ref ref;", "chain2_ref_init(&ref, r0);", "chain2_ref_step(&ref, r);",
                   "Reset: call chain2_init again (and ref_init)", "ERR_INPUT", "FOGEN_CHAIN2_NO_SIM"):
        assert needle in guide, needle
    assert h.index("chain2_ref_step(") < h.index("void chain2_control_law(")     # firmware part first
    licence = "The generated code is not covered by fogen's licence; you may use it without restriction."
    for name, text in code.files.items():
        if not name.endswith(".json"):
            assert licence in "\n".join(text.splitlines()[:6]), name

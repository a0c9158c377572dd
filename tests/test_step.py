"""The emitted controller step: the adaptive laws advanced by the fixed-memory
integrator, against the Python twin of the integrator, and its status codes."""

import numpy as np
import pytest
import sympy as sp

from support.helpers import c_source, chain_spec, make_spec
from fogen.codegen.binding import bind
from fogen.toolchain.cbuild import compile_shared, load
from fogen.codegen.emit import emit
from fogen.codegen.signatures import STATUS
from fogen.fractional.fixed_memory import FixedMemoryIntegrator, design_scheme
from fogen.core.symbols import states


x1, x2 = states(2)


class Step:
    """<name>_init / <name>_step through the manifest's binding."""

    def __init__(self, code):
        cdll = load(compile_shared(code.files, f"{code.name}.c"))
        self.lib = bind(cdll, code.manifest)
        self.mem = self.lib.struct("ctrl")
        self.n_est = code.sizes["NEST"]

    def init(self, h, est0):
        return self.lib.init(self.mem, h, self.lib.as_array(est0))

    def step(self, t, x, r, dr):
        u = self.lib.as_array([12345.0])
        status = self.lib.step(self.mem, t, self.lib.as_array(x), r, dr, u)
        return status, float(u[0])


def _spec(**kw):
    return make_spec([[x1**2], [x1 * x2]], alpha=sp.Rational(7, 10), **kw)


def test_step_integrates_the_laws_like_the_python_twin(controller_of):
    """With the plant held still, D^a est = law(t, x, r, dr, est) is an
    ordinary Caputo system; step() must advance it exactly like the Python
    fixed-memory integrator without graded start-up."""
    ctrl = controller_of(_spec())
    code = emit(ctrl)
    st = Step(code)
    m = ctrl.model
    h = m.h
    est0 = np.linspace(-0.5, 0.5, m.n_est)
    x, r, dr = np.array([0.3, -0.2]), 0.1, 0.05
    assert st.init(h, est0) == 0
    law = lambda t, e: st.lib.evaluate("adaptive_law", t, x, r, dr, e)[0]
    scheme = design_scheme(m.alpha, h, m.horizon, m.tol, graded_startup=True)
    twin = FixedMemoryIntegrator(scheme, est0, law(0.0, est0), graded_startup=False)
    est = est0
    for k in range(300):
        t = k * h
        status, u = st.step(t, x, r, dr)
        assert status == 0
        (u_ref,) = st.lib.evaluate("control", t, x, r, dr, est)
        assert u == pytest.approx(float(u_ref[0]), rel=1e-12, abs=1e-14)
        # the twin: predict, evaluate, correct, evaluate, commit -> estimates at sample k+1
        tn = twin.next_time()
        assert tn == pytest.approx((k + 1) * h, rel=1e-12)
        yp = twin.predict()
        y = twin.correct(law(tn, yp))
        twin.commit(y, law(tn, y))
        est = y


def test_d_max_is_a_hard_bound_through_the_history(controller_of):
    """With design.D_max the step keeps the STORED D_hat in [0, D_max] (docs/method.md#d-max-projection):
    a corrected value beyond the bound is set to it and the committed f is the one whose corrector
    gives the bound, so the fractional memory does not push it back out. Against the Python twin
    with the same projection; the plant is held at a state that drives D_hat up."""
    from support.helpers import with_modifications

    ctrl = controller_of(with_modifications(_spec(eta=40), D_max=0.5, boundary_layer=sp.Rational(1, 10)))
    code = emit(ctrl)
    st = Step(code)
    m = ctrl.model
    h, iD, D_max = m.h, m.n_est - 1, float(m.D_max)
    est0 = np.zeros(m.n_est)
    x, r, dr = np.array([0.8, -0.6]), 0.0, 0.0
    assert st.init(h, est0) == 0
    law = lambda t, e: st.lib.evaluate("adaptive_law", t, x, r, dr, e)[0]
    scheme = design_scheme(m.alpha, h, m.horizon, m.tol, graded_startup=True)
    twin = FixedMemoryIntegrator(scheme, est0, law(0.0, est0), graded_startup=False)
    est_c = np.zeros(m.n_est)
    clamped = 0
    for k in range(400):
        assert st.step(k * h, x, r, dr)[0] == 0
        st.lib.estimates(st.mem, est_c)
        if k == 0:
            continue
        tn = twin.next_time()
        y = twin.correct(law(tn, twin.predict()))
        f = law(tn, y)
        clamped += y[iD] > D_max
        y, f = twin.clamp(iD, 0.0, D_max, y, f)
        twin.commit(y, f)
        np.testing.assert_allclose(est_c, y, rtol=1e-12, atol=1e-14)
        assert 0.0 <= est_c[iD] <= D_max
    assert clamped > 100          # the bound was active for most of the run


@pytest.mark.parametrize("bad", ["nan_x", "inf_r", "nan_t"])
def test_non_finite_input_keeps_last_u(controller_of, bad):
    ctrl = controller_of(_spec())
    st = Step(emit(ctrl))
    assert st.init(0.01, np.zeros(ctrl.model.n_est)) == 0
    status, u_good = st.step(0.0, [0.3, 0.1], 0.0, 0.0)
    assert status == 0 and np.isfinite(u_good)
    args = {"nan_x": (0.01, [np.nan, 0.1], 0.0, 0.0), "inf_r": (0.01, [0.3, 0.1], np.inf, 0.0),
            "nan_t": (np.nan, [0.3, 0.1], 0.0, 0.0)}[bad]
    status, u = st.step(*args)
    assert status == 1 and u == u_good
    status, u = st.step(0.01, [0.3, 0.1], 0.0, 0.0)      # the sample that was refused, taken again
    assert status == 0 and np.isfinite(u)


def test_vanishing_gain_is_refused(controller_of):
    ctrl = controller_of(_spec(g=x1))
    st = Step(emit(ctrl))
    assert st.init(0.01, np.zeros(ctrl.model.n_est)) == 0
    status, u = st.step(0.0, [0.0, 0.1], 0.0, 0.0)
    assert status == 2 and u == 0.0                     # no valid u yet: 0
    status, u = st.step(0.0, [0.5, 0.1], 0.0, 0.0)
    assert status == 0 and np.isfinite(u)


def test_init_rejects_another_step(controller_of):
    ctrl = controller_of(chain_spec(2))
    st = Step(emit(ctrl))
    assert st.init(0.02, np.zeros(ctrl.model.n_est)) == 4
    assert st.init(0.01, np.full(ctrl.model.n_est, np.nan)) == 1
    assert st.init(0.01, np.zeros(ctrl.model.n_est)) == 0


# --------------------------------------------------------------------------
# counters, status, fast-math: a C program against the emitted file

def _harness_run(code, tmp_path, mode: str, cflags=()) -> dict[str, str]:
    """Build the emitted file with `cflags` (the harness itself: plain strict flags) and run it."""
    import subprocess

    from fogen.toolchain.compilers import STRICT_FLAGS, host_cc

    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "harness.c").write_text(c_source("step_harness.c.in", name=code.name, NAME=code.name.upper()))
    cc = host_cc()
    objs = []
    for src, flags in (("harness.c", ()), (f"{code.name}.c", tuple(cflags))):
        obj = tmp_path / (src[:-2] + ".o")
        cmd = [cc, *STRICT_FLAGS, "-O2", *flags, "-c", str(tmp_path / src), "-o", str(obj)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0 and not proc.stderr, " ".join(cmd) + "\n" + proc.stderr
        objs.append(str(obj))
    exe = tmp_path / "harness"
    subprocess.run([cc, *objs, "-o", str(exe), "-lm"], check=True)
    out = subprocess.run([str(exe), mode], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    return dict(line.split() for line in out.stdout.splitlines())


@pytest.mark.parametrize("precision", ["double", "float"])
def test_counters_saturate_without_reinitialisation(controller_of, tmp_path, precision):
    """steps and the integrator's node counter near UINT32_MAX, then past it: the
    controller keeps its memory (u and estimates bit-identical to an unforced twin,
    i.e. no re-initialisation at a wrapped "sample 0"), the counters stay at UINT32_MAX,
    and the status says the integrator is past its validated horizon."""
    ctrl = controller_of(_spec())
    code = emit(ctrl, precision)
    v = _harness_run(code, tmp_path, "saturate")
    for k in range(60, 70):
        assert v[f"u.a.{k}"] == v[f"u.b.{k}"], k
        assert int(v[f"st.a.{k}"]) == STATUS["OK"][0]
        assert int(v[f"st.b.{k}"]) == STATUS["BEYOND_HORIZON"][0]
    for j in range(ctrl.model.n_est):
        assert v[f"est.a.{j}"] == v[f"est.b.{j}"], j
    assert int(v["steps"]) == int(v["nodes"]) == 2 ** 32 - 1
    assert int(v["last"]) == STATUS["BEYOND_HORIZON"][0]


@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("flags", [(), ("-ffast-math",), ("-ffinite-math-only",)], ids=["ieee", "fast-math",
                                                                                        "finite-math-only"])
def test_finiteness_checks_survive_fast_math(controller_of, tmp_path, precision, flags):
    """Non-finite t, x, r, dr or est0 are refused (and an overflowing u is caught) whether
    the emitted file is built with IEEE semantics or with -ffast-math / -ffinite-math-only,
    under which isfinite() may be folded to 1: the checks test the IEEE bit patterns."""
    code = emit(controller_of(_spec()), precision)
    v = _harness_run(code, tmp_path, "bad", flags)
    E = {k: str(val) for k, (val, _) in STATUS.items()}
    assert v["ok"] == E["OK"]
    for case in ("nan_x", "inf_r", "nan_t", "nan_dr"):
        assert v[case] == E["ERR_INPUT"], (case, v)
    assert v["u1"] == v["u0"]                     # a refused sample keeps the last u
    assert v["init_inf"] == E["ERR_INPUT"]
    assert v["big"] == E["ERR_NONFINITE"] and v["last"] == E["ERR_NONFINITE"]

"""The emitted controller step: the adaptive laws advanced by the fixed-memory
integrator, against the Python twin of the integrator, and its status codes."""

import ctypes

import numpy as np
import pytest
import sympy as sp

from support.helpers import chain_spec, make_spec
from fogen.toolchain.cbuild import CFunctions, compile_shared, load
from fogen.codegen.emit import emit
from fogen.fractional.fixed_memory import FixedMemoryIntegrator, design_scheme
from fogen.core.symbols import states


x1, x2 = states(2)


class Step:
    """ctypes access to <name>_init / <name>_step."""

    def __init__(self, code):
        self.lib = load(compile_shared(code.files, f"{code.name}.c"))
        p = code.name
        size = getattr(self.lib, f"{p}_ctrl_size")
        size.restype = ctypes.c_ulong
        self.mem = (ctypes.c_char * size())()
        self.init_f = getattr(self.lib, f"{p}_init")
        self.init_f.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
        self.step_f = getattr(self.lib, f"{p}_step")
        self.step_f.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_double,
                                ctypes.c_double, ctypes.POINTER(ctypes.c_double)]
        self.cf = CFunctions(self.lib, p, code.functions, "double", code.sizes["WORK_SIZE"])
        self.n_est = code.sizes["NEST"]

    def init(self, h, est0):
        est0 = np.ascontiguousarray(est0, dtype=float)
        return self.init_f(self.mem, h, est0.ctypes.data)

    def step(self, t, x, r, dr):
        x = np.ascontiguousarray(x, dtype=float)
        u = ctypes.c_double(12345.0)
        status = self.step_f(self.mem, t, x.ctypes.data, r, dr, ctypes.byref(u))
        return status, u.value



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
    law = lambda t, e: st.cf("adaptive_law", t, x, r, dr, e)[0]
    scheme = design_scheme(m.alpha, h, m.horizon, m.tol, graded_startup=True)
    twin = FixedMemoryIntegrator(scheme, est0, law(0.0, est0), graded_startup=False)
    est = est0
    for k in range(300):
        t = k * h
        status, u = st.step(t, x, r, dr)
        assert status == 0
        (u_ref,) = st.cf("control", t, x, r, dr, est)
        assert u == pytest.approx(float(u_ref[0]), rel=1e-12, abs=1e-14)
        # the twin: predict, evaluate, correct, evaluate, commit -> estimates at sample k+1
        tn = twin.next_time()
        assert tn == pytest.approx((k + 1) * h, rel=1e-12)
        yp = twin.predict()
        y = twin.correct(law(tn, yp))
        twin.commit(y, law(tn, y))
        est = y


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

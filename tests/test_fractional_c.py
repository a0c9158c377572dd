"""The C integrator rendered from templates/fracint.{h,c}.j2: strict
compilation, agreement with the Python twin, API properties."""

import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from support.c_integrator import STRICT_FLAGS, CIntegrator, compile_check, translation_unit
from fogen.codegen.integrator_c import double_literal, render_integrator
from fogen.fractional.fixed_memory import FixedMemoryPECE, design_scheme

H = 0.01


def chua(t, x):
    x1, x2, x3 = x
    return np.array([x2 + (10.0 / 7.0) * (x1 - x1 * x1 * x1), x3 + 10.0 * x1 - x2, -(100.0 / 7.0) * x2])


def lin(t, y):
    return -1.0 * y


SCHEMES = {
    "frac": lambda: design_scheme(0.5, H, 100.0),
    "frac_nograde": lambda: design_scheme(0.7, H, 100.0, graded_startup=False),
    "classical": lambda: design_scheme(1.0, H, 100.0),
}


@pytest.mark.parametrize("which", sorted(SCHEMES))
@pytest.mark.parametrize("real,hist,dim", [("double", "double", 1), ("float", "double", 3), ("float", "float", 2)])
def test_strict_compile(which, real, hist, dim):
    compile_check(translation_unit(SCHEMES[which](), dim, real, hist), extra=("-O2", "-Wvla"))


def _nm(text):
    with tempfile.TemporaryDirectory() as d:
        c = Path(d) / "tu.c"
        c.write_text(text)
        o = Path(d) / "tu.o"
        subprocess.run(["gcc", *STRICT_FLAGS, "-O0", "-c", str(c), "-o", str(o)], check=True)
        out = subprocess.run(["nm", str(o)], capture_output=True, text=True, check=True).stdout
    syms = []
    for line in out.splitlines():
        parts = line.split()
        syms.append((parts[-2], parts[-1]))
    return syms


def test_symbols_prefixed_no_libm_one_implementation():
    """Two instances of different dimension: one implementation (the static
    functions and each table appear once), prefixed public symbols, no libm."""
    s = design_scheme(0.5, H, 100.0)
    h, c = render_integrator(s, "plant", 1, "my_real", "my_hist", double_literal,
                             instances={"plant_a_fi": 1, "plant_b_fi": 3})
    assert c.count("static void plant_fm_commit(") == 1
    assert c.count("static const my_hist plant_fm_tab[]") == 1
    assert h.count("fixed-memory fractional integrator (one implementation") == 1   # the doc block once
    text = "#include <stdint.h>\ntypedef double my_real;\ntypedef double my_hist;\n" + h + c
    syms = _nm(text)
    assert not [n for t, n in syms if t == "U"]          # no libm, no other imports
    for t, n in syms:
        if t.upper() in "TDRB" and not n.startswith("."):
            assert n.startswith(("plant_a_fi_", "plant_b_fi_", "plant_fm_")), n
    assert not [n for t, n in syms if t in "DdBb"]       # no mutable statics
    names = {n for _, n in syms}
    for p in ("plant_a_fi", "plant_b_fi"):
        for fn in ("init", "next_time", "predict", "correct", "commit", "beyond_horizon"):
            assert f"{p}_{fn}" in names
    for macro in ("PLANT_A_FI_DIM 1", "PLANT_A_FI_WINDOW 4", f"PLANT_A_FI_MODES {s.M}",
                  f"PLANT_A_FI_HIST_PER_STATE {s.memory_per_state}"):
        assert f"#define {macro}" in h
    assert "#define PLANT_B_FI_DIM 3" in h
    code = re.sub(r"/\*.*?\*/", "", c + h, flags=re.S)
    for banned in ("malloc", "exp(", "pow(", "#include"):
        assert banned not in code


def test_render_is_deterministic_and_uses_literal():
    s = design_scheme(0.9, H, 50.0)
    a = render_integrator(s, "x_fi", 2, "r_t", "h_t", double_literal)
    b = render_integrator(design_scheme.__wrapped__(0.9, H, 50.0), "x_fi", 2, "r_t", "h_t", double_literal)
    assert a == b
    tagged = render_integrator(s, "x_fi", 2, "r_t", "h_t", lambda x: "LIT(%r)" % x)[1]
    # every floating constant in the tables went through literal()
    body = re.sub(r"/\*.*?\*/", "", tagged, flags=re.S)
    assert "LIT(" in body
    body = re.sub(r"LIT\([^)]*\)", "", body)
    assert not re.findall(r"\d\.\d|\d[eE][+-]?\d", body)


def test_c_matches_python_bitwise_or_1e13():
    for alpha, f, prob, dim, y0, T in ((0.5, lin, 0, 1, [1.0], 100.0),
                                       (0.98, chua, 1, 3, [0.8, -2.0, 1.0], 5.0),
                                       (1.0, chua, 1, 3, [0.8, -2.0, 1.0], 5.0)):
        s = design_scheme(alpha, H, T)
        ci = CIntegrator(s, dim)
        for graded in (True, False):
            t, y, fl = ci.run(prob, [1.0], y0, T, graded=graded)
            sol = FixedMemoryPECE(s, graded).solve(f, y0, int(round(T / H)))
            tp, yp, flp = sol.t, sol.y, sol.beyond
            assert np.array_equal(t, tp[1:])
            assert np.abs(y - yp[1:]).max() <= 1e-13 * np.abs(yp).max()
            assert np.array_equal(fl, flp[1:])


def test_delayed_corrector_and_const_calls():
    """predict right after init / commit, and correct+commit one 'sample'
    later, gives the same trajectory; predict/correct leave the state alone."""
    s = design_scheme(0.7, H, 10.0)
    ci = CIntegrator(s, 3)
    x0 = np.array([0.8, -2.0, 1.0])
    a = ci.new_state()
    ci.init(a, x0, chua(0.0, x0), graded=False)
    ref = []
    for _ in range(300):
        t = ci.next_time(a)
        yp = ci.predict(a)
        y = ci.correct(a, chua(t, yp))
        ci.commit(a, y, chua(t, y))
        ref.append(y)
    # delayed use: the prediction is made at the end of sample k ...
    b = ci.new_state()
    ci.init(b, x0, chua(0.0, x0), graded=False)
    pending = (ci.next_time(b), ci.predict(b))
    out = []
    for _ in range(300):
        before = b.raw
        t, yp = pending                        # ... and corrected at sample k+1
        assert abs(t - ci.next_time(b)) == 0.0
        y = ci.correct(b, chua(t, yp))
        assert b.raw == before                 # correct did not touch the state
        ci.predict(b)
        assert b.raw == before
        ci.commit(b, y, chua(t, y))
        out.append(y)
        pending = (ci.next_time(b), ci.predict(b))
    assert np.array_equal(np.array(ref), np.array(out))
    assert ci.lib.fx_state_size() == 4 + 4 + 8 * 3 * (2 + s.K + s.M)    # k, graded, history


def test_float_value_type_with_double_history():
    s = design_scheme(0.5, H, 100.0)
    yd = CIntegrator(s, 1).run(0, [1.0], [1.0], 100.0)[1]
    yf = CIntegrator(s, 1, real="float", hist="double").run(0, [1.0], [1.0], 100.0)[1]
    assert np.abs(yf - yd).max() <= 2e-7

"""The fixed-memory Caputo differentiator (fogen/fractional/differentiator.py; its C is
the one every firmware build ships, templates/ref.{h,c}.j2, rendered on its own by
fogen.codegen.differentiator_c): exact Caputo derivatives, the L1 error bound and
order, jumps, C vs the Python twin (bit for bit), float rounding bounds, fixed
memory, the saturating counter and the horizon flag. The long run (1.2e6 samples) is
benchmarks/differentiator_long_run.py, run by `make soak`."""

import ctypes
import math
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
import sympy as sp

from support.c_differentiator import (COMPILERS, STRICT_FLAGS, CDifferentiator, compile_check, float_literal,
                                      translation_unit)
from support.differentiator_bounds import exact, l1_bound, soe_bound
from fogen.core.symbols import TIME, unit_step
from fogen.codegen.differentiator_c import render_differentiator
from fogen.codegen.integrator_c import double_literal
from fogen.fractional.caputo import reference_signal
from fogen.fractional.differentiator import (
    COUNTER_MAX,
    MODE_FLUSH,
    FixedMemoryDifferentiator,
    design_differentiator,
    differentiate,
    l1_full_memory,
)
from fogen.fractional.weights import l1_weights

t = TIME
H = 0.01
U_FLOAT = 2.0 ** -24
U_DOUBLE = 2.0 ** -53


def scheme(alpha, h=H, horizon=100.0):
    return design_differentiator(alpha, h, horizon)


def samples(expr, h, n):
    tt = np.arange(n + 1) * h
    return tt, reference_signal(expr, 0.5).value(tt)


SIGNALS = {          # expr, max|r'|, max|r''| on t >= 0 (the polynomial: on [0, 10])
    "sin": (sp.sin(t / 2), 0.5, 0.25),
    "cos3": (2 * sp.cos(3 * t), 6.0, 18.0),
    "texp": (3 + t * sp.exp(-t), 1.0, 2.0),
    "poly": (1 + t - sp.Rational(1, 10) * t ** 2, 1.0, 0.2),
}


# --------------------------------------------------------------------------- design

def test_design_contract():
    s = scheme(0.5)
    assert s is scheme(0.5)                                   # cached
    with pytest.raises(Exception):
        s.K = 3                                               # frozen
    assert (s.K, s.M) == (4, len(s.lam)) and s.memory_per_state == s.K + s.M + 1
    assert s.kernel_rel_err <= s.tol and s.valid_horizon >= s.fit_horizon == 10 * s.horizon
    assert s.horizon_steps == math.floor(s.valid_horizon / s.h * (1 + 1e-12))
    # the SOE is that of tau^-alpha / Gamma(1-alpha) on [K h, valid_horizon]
    tau = np.geomspace(s.K * s.h, s.valid_horizon, 20000)
    kern = tau ** -s.alpha / math.gamma(1 - s.alpha)
    assert np.abs(s.soe()(tau) / kern - 1).max() <= s.tol
    lam, W = np.array(s.lam), np.array(s.soe_weight)
    assert np.allclose(s.F, -np.expm1(-lam * s.h), rtol=1e-14, atol=0)
    assert np.allclose(s.B, W * np.exp(-lam * s.K * s.h) * np.array(s.F) / (lam * s.h), rtol=1e-13, atol=0)
    assert np.allclose(s.b, l1_weights(0.5, s.h, s.K), rtol=1e-15, atol=0)
    one = scheme(1.0)
    assert one.classical and one.memory_per_state == 1 and one.b == (1 / H,) and one.M == 0
    for bad in ((0.0, H, 1.0), (1.5, H, 1.0), (0.5, 0.0, 1.0), (0.5, H, -1.0)):
        with pytest.raises(ValueError):
            design_differentiator(*bad)


def test_l1_weights_without_cancellation():
    a, n = 0.98, 10 ** 6
    b = l1_weights(a, 1.0, n)
    d = [0, 1, 10, 1000, n - 1]
    import mpmath
    with mpmath.workdps(40):
        ref = [float((mpmath.mpf(k) + 1) ** (1 - mpmath.mpf(a)) - mpmath.mpf(k) ** (1 - mpmath.mpf(a)))
               / math.gamma(2 - a) for k in d]
    assert np.allclose(b[d], ref, rtol=4e-15, atol=0)
    assert np.all(np.diff(b) < 0) and b[-1] > 0


# --------------------------------------------------------------------------- accuracy

@pytest.mark.parametrize("alpha", [0.5, 0.98])
def test_linear_reference_is_exact_up_to_the_kernel_fit(alpha):
    """r = 2 - 0.5 t (r(0) != 0: the constant does not count): L1 is exact, so the
    only error is the kernel fit, D^alpha r = -0.5 t^(1-alpha)/Gamma(2-alpha)."""
    s = scheme(alpha)
    n = 10_000
    tt = np.arange(n + 1) * H
    r = 2.0 - 0.5 * tt
    out, _, _ = CDifferentiator(s).run(r)
    ex = exact(2 - t / 2, alpha, tt[1:])
    assert np.allclose(ex, -0.5 * tt[1:] ** (1 - alpha) / math.gamma(2 - alpha), rtol=1e-14, atol=0)
    assert np.all(np.abs(out - ex) <= soe_bound(s, 0.5, tt[1:]) + 1e-13)


def test_constant_reference_gives_exactly_zero():
    for alpha in (0.5, 1.0):
        for real, hist in (("double", "double"), ("float", "float")):
            out, _, _ = CDifferentiator(scheme(alpha), real, hist).run(np.full(500, 7.25))
            assert np.all(out == 0.0)


@pytest.mark.parametrize("name", sorted(SIGNALS))
@pytest.mark.parametrize("alpha", [0.5, 0.98])
def test_against_exact_caputo(name, alpha):
    """|fixed - D^alpha r| <= L1 bound + kernel-fit bound at every sample (t <= 10)."""
    expr, r1, r2 = SIGNALS[name]
    s = scheme(alpha)
    n = 1000
    tt = np.arange(n + 1) * H
    r = reference_signal(expr, alpha).value(tt)
    out, _, _ = CDifferentiator(s).run(r)
    err = np.abs(out - exact(expr, alpha, tt[1:]))
    assert np.all(err <= l1_bound(alpha, r2, H) + soe_bound(s, r1, tt[1:]) + 1e-12)
    full = l1_full_memory(alpha, H, r)
    assert np.all(np.abs(out - full) <= soe_bound(s, r1, tt[1:]) + 1e-12)


@pytest.mark.parametrize("alpha", [0.5, 0.95])
@pytest.mark.parametrize("name", ["sin", "poly"])
def test_convergence_order(alpha, name):
    """Observed order of the fixed-memory scheme on [0, 10]: 2 - alpha (+-0.03)."""
    expr = SIGNALS[name][0]
    errs = []
    for h in (0.01, 0.005, 0.0025):
        s = design_differentiator(alpha, h, 10.0)
        n = int(round(10.0 / h))
        tt = np.arange(n + 1) * h
        ref = reference_signal(expr, alpha)
        out = differentiate(s, ref.value(tt))
        errs.append(np.abs(out - ref.caputo(tt[1:])).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - (2 - alpha)) <= 0.03), orders


def test_alpha_one_is_the_backward_difference():
    s = scheme(1.0)
    n = 1000
    tt = np.arange(n + 1) * H
    r = np.sin(tt / 2)
    out, flags, _ = CDifferentiator(s).run(r)
    assert np.array_equal(out, np.diff(r) * (1 / H)) and not flags.any()
    assert np.all(np.abs(out - 0.5 * np.cos(tt[1:] / 2)) <= 0.5 * 0.25 * H + 1e-12)   # l1_bound(1, ...)
    assert np.array_equal(out, differentiate(s, r))


@pytest.mark.parametrize("alpha", [0.5, 0.98])
def test_jump_is_a_one_step_ramp(alpha):
    """r = 1 + U(t - 2), jump on the sample k0 = 200: output J b_m at t_k0 + m h
    (the exact derivative of the ramp over the step before the jump); relative to
    the exact J (t - t_k0)^-alpha / Gamma(1-alpha):
    -alpha/(2m) <= ratio - 1 <= -alpha/(2m) + alpha(1+alpha)/(6 m^2)."""
    s = scheme(alpha)
    n, k0 = 3000, 200
    r = np.where(np.arange(n + 1) >= k0, 2.0, 1.0)
    out, _, _ = CDifferentiator(s).run(r)
    assert np.all(out[:k0 - 1] == 0.0)
    assert out[k0 - 1] == s.b[0]                               # at the jump sample: h^-a/Gamma(2-a)
    m = np.arange(1, n - k0 + 1)
    after = out[k0:]
    bm = l1_weights(alpha, H, n)[m]
    assert np.array_equal(after[:s.K - 1], np.array(s.b[1:]))  # still in the window: exact weights
    assert np.all(np.abs(after / bm - 1) <= s.tol + 1e-12)    # older: kernel fit only
    tt = np.arange(n + 1) * (2.0 / k0)
    ex = exact(1 + unit_step(t - 2), alpha, tt[k0 + 1:])
    assert np.allclose(ex, (m * H) ** -alpha / math.gamma(1 - alpha), rtol=1e-13, atol=0)
    g = after / ((m * H) ** -alpha / math.gamma(1 - alpha)) - 1
    lo = -alpha / (2 * m) - s.tol - 1e-12
    hi = -alpha / (2 * m) + alpha * (1 + alpha) / (6 * m ** 2) + s.tol + 1e-12
    assert np.all((lo <= g) & (g <= hi))


# --------------------------------------------------------------------------- C vs Python twin

def _bits(x):
    x = np.asarray(x)
    return x.view(np.uint64 if x.dtype == np.float64 else np.uint32)


def _mixed_signal(n, h, seed=3):
    tt = np.arange(n + 1) * h
    rng = np.random.default_rng(seed)
    return 0.7 + np.sin(0.5 * tt) + 0.2 * tt - 0.3 * (tt >= 30.0) + 1e-3 * rng.standard_normal(n + 1)


@pytest.mark.parametrize("alpha", [0.5, 0.98, 1.0])
def test_c_double_is_bit_identical_to_the_twin(alpha):
    s = scheme(alpha)
    r = _mixed_signal(20_000, H)
    c = CDifferentiator(s)
    out, flags, k = c.run(r)
    tw = FixedMemoryDifferentiator(s)
    tw.init(r[0])
    ref = np.array([tw.step(v) for v in r[1:]])
    assert np.array_equal(_bits(out), _bits(ref))
    assert k == tw.k == 20_000 and not flags.any() and not tw.beyond_horizon()
    # the step-by-step ctypes API is the same function
    st = c.new_state()
    c.init(st, r[0])
    assert [c.step(st, v) for v in r[1:200]] == list(out[:199])


@pytest.mark.parametrize("window", [1, 2, 7])
def test_other_windows(window):
    s = design_differentiator(0.7, H, 50.0, 1e-7, window=window)
    assert s.K == window
    tt = np.arange(5001) * H
    r = np.sin(0.3 * tt)
    out, _, _ = CDifferentiator(s).run(r)
    assert np.array_equal(_bits(out), _bits(differentiate(s, r)))
    assert np.all(np.abs(out - l1_full_memory(0.7, H, r)) <= soe_bound(s, 0.3, tt[1:]) + 1e-12)


@pytest.mark.parametrize("alpha", [0.5, 0.98])
def test_c_float_is_bit_identical_to_the_float_twin(alpha):
    """hist = float: the twin with np.float32 reproduces the C bit for bit;
    real = float, hist = double: the C output is the double result rounded once."""
    s = scheme(alpha)
    r = _mixed_signal(20_000, H)
    rf = r.astype(np.float32)
    out_ff, _, _ = CDifferentiator(s, "float", "float").run(rf)
    tw = FixedMemoryDifferentiator(s, np.float32)
    tw.init(rf[0])
    ref = np.array([tw.step(v) for v in rf[1:]], dtype=np.float32)
    assert np.array_equal(_bits(out_ff), _bits(ref))
    out_fd, _, _ = CDifferentiator(s, "float", "double").run(rf)
    assert np.array_equal(_bits(out_fd), _bits(differentiate(s, rf.astype(float)).astype(np.float32)))


def float_rounding_bound(s, r, u):
    """First-order bound on |computed - exact arithmetic| for a history type with
    unit roundoff u, fed the samples r (exactly representable).  Per mode,
    e_n = (1 - F) e_{n-1} + u (|z_n| + 4 |B d_old| + 3 |F z_{n-1}|)  (tables, the
    difference d, the products and the two additions each round once); the output
    adds the sequential sum, (M + K - 1) u (sum |z| + sum |b_d d|), and the window
    products, 3 u sum |b_d d|."""
    K, M = s.K, s.M
    delta = np.diff(np.asarray(r, dtype=float))
    n = delta.size
    old = np.concatenate([np.zeros(K), delta[:-K]]) if n > K else np.zeros(n)
    F, B = np.array(s.F), np.array(s.B)
    bound = np.zeros(n)
    abs_z_sum = np.zeros(n)
    for m in range(M):
        a = [1.0, -(1.0 - F[m])]
        z = scipy.signal.lfilter([1.0], a, B[m] * old)
        z_prev = np.concatenate([[0.0], z[:-1]])
        rho = u * (np.abs(z) + 4 * np.abs(B[m] * old) + 3 * np.abs(F[m] * z_prev))
        bound += scipy.signal.lfilter([1.0], a, rho)
        abs_z_sum += np.abs(z)
    win = np.zeros(n)
    for d, bd in enumerate(s.b):
        win[d:] += np.abs(bd * delta[:n - d])
    bound += (M + K - 1) * u * (abs_z_sum + win) + 3 * u * win
    bound += M * MODE_FLUSH / F.min()      # flushing decayed modes (at different times in each precision)
    return 1.01 * bound             # first-order terms only: 1 % for the O(u^2 n) rest


@pytest.mark.parametrize("alpha,h", [(0.5, 0.001), (0.98, 0.001), (0.5, 0.01)])
def test_float_within_the_rounding_bound(alpha, h):
    """hist = float vs the double C on the same float samples: within
    float_rounding_bound (+ the same bound for the double run) at every sample;
    vs the exact derivative: + L1 bound + kernel fit + the float quantisation of the
    samples, amplified by at most 2 b_0 (sum of |L1 coefficients| of r_j)."""
    s = design_differentiator(alpha, h, 100.0)
    n = int(round(100.0 / h))
    tt = np.arange(n + 1) * h
    for expr, r1, r2 in (SIGNALS["sin"], (1 + t, 1.0, 0.0)):
        ref = reference_signal(expr, alpha)
        r = ref.value(tt)
        rf = r.astype(np.float32)
        out_ff, _, _ = CDifferentiator(s, "float", "float").run(rf)
        out_dd, _, _ = CDifferentiator(s).run(rf.astype(float))
        bnd = float_rounding_bound(s, rf, U_FLOAT) + float_rounding_bound(s, rf, U_DOUBLE)
        dev = np.abs(out_ff.astype(float) - out_dd)
        assert np.all(dev <= bnd), (dev / bnd).max()
        # sum |coefficients of r_j| <= 2 b_0 for L1; the kernel fit adds <= 2 tol sum_d b_d
        coef = 2 * s.b[0] + 2 * s.tol * h ** -alpha * n ** (1 - alpha) / math.gamma(2 - alpha)
        quant = coef * np.abs(rf.astype(float) - r).max()
        err = np.abs(out_ff - ref.caputo(tt[1:]))
        total = bnd + quant + l1_bound(alpha, r2, h) + soe_bound(s, r1, tt[1:]) + 1e-12
        assert np.all(err <= total)


# --------------------------------------------------------------------------- memory, counter, horizon

def _layout(s, ct):
    """The C struct <prefix>_ref (templates/ref.h.j2) and its history fields."""
    if s.classical:
        hist = [("r_last", ct)]
        fields = hist + [("k", ctypes.c_uint32)]
    else:
        hist = [("win", ct * s.K), ("z", ct * s.M), ("r_last", ct)]
        fields = hist + [("pos", ctypes.c_int32), ("k", ctypes.c_uint32)]
    return type("Layout", (ctypes.Structure,), {"_fields_": fields}), hist


@pytest.mark.parametrize("hist,ct,dt", [("double", ctypes.c_double, np.float64), ("float", ctypes.c_float, np.float32)])
def test_decayed_modes_are_flushed_and_the_state_matches_the_twin(hist, ct, dt):
    """After a step the reference is constant and every mode decays; none may
    become subnormal (x86 runs ~20x slower on subnormals): |z| >= 2^-126 or z = 0.
    The C state equals the twin's field by field, bit for bit."""
    s = scheme(0.5)
    c = CDifferentiator(s, hist, hist)
    layout, _ = _layout(s, ct)
    st = c.new_state()
    view = layout.from_buffer(st)
    tw = FixedMemoryDifferentiator(s, dt)
    r = np.where(np.arange(6001) >= 100, 1.5, 0.5).astype(dt)
    c.init(st, r[0])
    tw.init(r[0])
    zero_after_nonzero = np.zeros(s.M, dtype=bool)
    seen = np.zeros(s.M, dtype=bool)
    for v in r[1:]:
        c.step(st, v)
        tw.step(v)
        z = np.array(view.z[:], dtype=dt)
        assert np.all((z == 0) | (np.abs(z) >= MODE_FLUSH))
        seen |= z != 0
        zero_after_nonzero |= seen & (z == 0)
    assert zero_after_nonzero.sum() >= 5                      # the fast modes were flushed
    assert np.array_equal(_bits(z), _bits(tw.z.astype(dt)))
    assert np.array_equal(_bits(np.array(view.win[:], dtype=dt)), _bits(np.array(tw.win, dtype=dt)))
    assert (view.k, view.pos, dt(view.r_last)) == (tw.k, tw.pos, tw.r_last)


def test_memory_is_fixed():
    """The state is the only mutable memory: its size follows from the macros and
    the layout, nothing outside it changes over 10^6 samples, and the object file
    has no writable data."""
    for alpha, hist, ct in ((0.5, "double", ctypes.c_double), (0.98, "float", ctypes.c_float),
                            (1.0, "double", ctypes.c_double)):
        s = scheme(alpha)
        c = CDifferentiator(s, hist, hist)
        layout, hist_fields = _layout(s, ct)                           # (win, z,) r_last
        assert c.state_size() == ctypes.sizeof(layout)
        assert sum(ctypes.sizeof(f[1]) for f in hist_fields) == s.memory_per_state * ctypes.sizeof(ct)
        hdr, _ = render_differentiator(s, "fd", hist, hist, double_literal)
        assert f"#define FD_REF_WINDOW {s.K} " in hdr and f"#define FD_REF_MODES {s.M} " in hdr
        for n in (1000, 1_000_000):
            r = np.sin(0.5 * np.arange(n + 1) * H)
            out, changed = c.guarded(r)
            assert changed == 0
            plain, _, _ = c.run(r)
            assert np.array_equal(_bits(out), _bits(plain))
    syms = _nm(translation_unit(scheme(0.5), driver=False))
    assert not [n for kind, n in syms if kind in "BDbdCGgSs"]          # no writable data at all


def _nm(text):
    with tempfile.TemporaryDirectory() as d:
        c = Path(d) / "tu.c"
        c.write_text(text)
        o = Path(d) / "tu.o"
        subprocess.run(["gcc", *STRICT_FLAGS, "-O0", "-c", str(c), "-o", str(o)], check=True)
        out = subprocess.run(["nm", str(o)], capture_output=True, text=True, check=True).stdout
    return [(line.split()[-2], line.split()[-1]) for line in out.splitlines()]


@pytest.mark.parametrize("alpha", [0.5, 1.0])
def test_counter_saturates_without_resetting_the_memory(alpha):
    s = design_differentiator(alpha, H, 0.5)
    c = CDifferentiator(s)
    r = _mixed_signal(3000, H)
    ref, ref_flags, k_ref = c.run(r)
    k0 = COUNTER_MAX - 1000                                   # set right after init
    out, flags, k_end = c.run(r, k0=k0)
    assert k_end == COUNTER_MAX and k_ref == 3000
    assert np.array_equal(_bits(out), _bits(ref))             # the memory never depends on k
    assert flags.all() == (not s.classical) and (flags.any() == (not s.classical))
    tw = FixedMemoryDifferentiator(s)
    tw.init(r[0])
    tw.k = k0
    twin = np.array([tw.step(v) for v in r[1:]])
    assert tw.k == COUNTER_MAX and np.array_equal(_bits(twin), _bits(ref))
    assert tw.beyond_horizon() == (not s.classical)
    assert COUNTER_MAX == 2 ** 32 - 1                         # the uint32_t k of <name>_ref
    wide = FixedMemoryDifferentiator(s, counter_max=2 ** 64 - 1)    # a wider counter: the same outputs
    wide.init(r[0])
    wide.k = 2 ** 64 - 10
    assert np.array_equal(_bits(np.array([wide.step(v) for v in r[1:]])), _bits(ref))
    assert wide.k == 2 ** 64 - 1


def test_beyond_horizon_flag():
    s = design_differentiator(0.5, H, 0.5)
    n = s.horizon_steps + 50
    out, flags, _ = CDifferentiator(s).run(np.sin(0.5 * np.arange(n + 1) * H))
    first = int(np.argmax(flags))
    assert first == s.horizon_steps                           # sample index horizon_steps + 1
    assert flags[first:].all() and not flags[:first].any()


# --------------------------------------------------------------------------- generated C

@pytest.mark.parametrize("alpha", [0.5, 0.98, 1.0])
@pytest.mark.parametrize("real,hist", [("double", "double"), ("float", "double"), ("float", "float")])
@pytest.mark.parametrize("compiler", sorted(COMPILERS))
def test_strict_compile(alpha, real, hist, compiler):
    import shutil
    if shutil.which(COMPILERS[compiler][0]) is None:
        pytest.skip(f"{compiler} not installed")
    compile_check(translation_unit(scheme(alpha), real, hist, driver=False), compiler)


def test_symbols_prefixed_no_libm():
    """Two units in one translation unit: every symbol carries its prefix, nothing is
    imported (no libm), the macros and a comment above each prototype are there."""
    s = scheme(0.5)
    h1, c1 = render_differentiator(s, "plant", "double", "double", double_literal)
    h2, c2 = render_differentiator(s, "plant2", "float", "double", double_literal)
    assert "static const plant_hist_real plant_ref_b[4]" in c1
    syms = _nm(h1 + h2 + c1 + c2)
    assert not [n for kind, n in syms if kind == "U"]          # no libm, no other imports
    for kind, n in syms:
        if kind.upper() in "TDRB" and not n.startswith("."):
            assert n.startswith(("plant_ref_", "plant2_ref_", "plant_finite", "plant2_finite")), n
    names = {n for _, n in syms}
    for p in ("plant", "plant2"):
        for fn in ("init", "step", "beyond_horizon", "size"):
            assert f"{p}_ref_{fn}" in names
    for macro in ("PLANT_REF_WINDOW 4", f"PLANT_REF_MODES {s.M}", f"PLANT_REF_HORIZON_STEPS {s.horizon_steps}u"):
        assert f"#define {macro}" in h1
    for banned in ("malloc", "exp(", "pow(", "static plant_real", "static plant_hist_real"):
        assert banned not in c1 + h1
    for decl in ("void plant_ref_init(", "plant_real plant_ref_step(", "int32_t plant_ref_beyond_horizon(",
                 "uint32_t plant_ref_size("):
        assert h1[:h1.index(decl)].rstrip().endswith("*/"), decl     # a comment right above each prototype
    with pytest.raises(ValueError):
        render_differentiator(s, "bad prefix", "double", "double", double_literal)
    with pytest.raises(ValueError):
        render_differentiator(s, "fd", "long double", "double", double_literal)


def test_render_is_deterministic():
    s = scheme(0.98)
    a = render_differentiator(s, "r", "float", "float", float_literal)
    b = render_differentiator(s, "r", "float", "float", float_literal)
    assert a == b
    assert a != render_differentiator(scheme(0.5), "r", "float", "float", float_literal)


# --------------------------------------------------------------------------- Cortex-M4F (QEMU)

@pytest.mark.target
def test_cortex_m4_matches_the_twin_bit_for_bit(tmp_path):
    """double (software) and float (FPU) builds on the Cortex-M4F under QEMU give
    exactly the Python twin's values (and the host's)."""
    from support import qemu as target
    from support.helpers import c_source, require_toolchain
    require_toolchain()
    s = scheme(0.98)
    hd, cd = render_differentiator(s, "fdd", "double", "double", double_literal)
    hf, cf = render_differentiator(s, "fdf", "float", "float", float_literal)
    n, kjump = 2000, 300
    src = tmp_path / "fracdiff_main.c"
    src.write_text(f"#define NSAMPLES {n}L\n#define KJUMP {kjump}L\n#include <stdio.h>\n"
                   + hd + cd + hf + cf + c_source("fracdiff_target_main.c"))
    elf = target.cross_compile([src], [], tmp_path / "fracdiff.elf", extra_cflags=STRICT_FLAGS)
    exe = target.host_compile([src], [], tmp_path / "fracdiff_host")
    on_target = target.run_qemu(elf, timeout=60)
    on_host = target.run_host(exe, timeout=60)
    assert on_target.exit_status == 0 and on_host.exit_status == 0, on_target.stderr
    tv, hv = target.parse_values(on_target.stdout), target.parse_values(on_host.stdout)
    assert {k: v.bits for k, v in tv.items() if k[0] in "df"} == {k: v.bits for k, v in hv.items() if k[0] in "df"}
    k = np.arange(1, n + 1)
    tk = k * 0.01
    r = np.concatenate([[0.5], 0.5 + 0.3 * tk - 0.01 * tk * tk + np.where(k >= kjump, 1.0, 0.0)])
    twin_d = differentiate(s, r)
    twf = FixedMemoryDifferentiator(s, np.float32)
    twf.init(np.float32(r[0]))
    twin_f = np.array([twf.step(np.float32(v)) for v in r[1:]], dtype=np.float32)
    assert sum(key[0] in "df" for key in tv) == 2 * (n // 97 + 1)
    for key, v in tv.items():
        if key[0] in "df":
            i = int(key[1:]) - 1
            expect = twin_d[i:i + 1].view(np.uint64) if key[0] == "d" else twin_f[i:i + 1].view(np.uint32)
            assert v.bits == int(expect[0]), key
    assert tv["size_f"].value == 4 * (2 + s.memory_per_state)      # k, pos: 4 bytes each on the M4

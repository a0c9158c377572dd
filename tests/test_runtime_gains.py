"""Runtime gains (docs/method.md#runtime-gains): the gains as a <name>_gains struct.

1. the spec key and the layout: design.runtime_gains, the model's gain symbols, the
   manifest's layout and defaults = <name>_gains_default = the spec's values; a
   constant-gain build has no trace of them;
2. <name>_set_gains / <name>_check_gains refuse non-finite, non-positive gains and a
   Gamma_i that is not symmetric positive definite (Cholesky, a failing third pivot
   included) with ERR_GAINS and keep the old gains: the next samples equal those of a
   controller that never saw the bad call; sim_init / smp_init refuse them too;
3. runtime vs constant: the runtime-gain C at gains G against the constant-gain C
   generated with G (a different spec), sample by sample and over closed loops in both
   drivers; fogen verify's check of the runtime build (random gains vs 40 digits, and the
   defaults vs the constant C) passes;
4. embedded: warning-free under the strict flags (gcc, clang, g++ as C++,
   arm-none-eabi-gcc), both precisions, with and without <NAME>_NO_SIM; the float object
   has no soft-double helper; the memory rules; the step with set gains on QEMU equals
   the host, and the target refuses bad gains as the host does.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import sympy as sp

import fogen
from support import qemu as target
from support.helpers import (ALL_MODIFICATIONS, COMPILERS, EXAMPLES, chain_spec, memory_violations, parallel,
                             require_toolchain, run, with_modifications)
from fogen.checks.report import public_functions
from fogen.checks.verify import REL_TOL_RUNTIME, verify
from fogen.codegen.binding import bind
from fogen.codegen.emit import emit
from fogen.core.errors import FogenError, SpecError
from fogen.design.derive import derive
from fogen.design.model import build_model, with_runtime_gains
from fogen.frontend.spec import load_spec, parse_spec
from fogen.simulation.simulate import simulate
from fogen.toolchain.cbuild import compile_shared, load

SAMPLED = EXAMPLES / "paper_second_order_sampled.yaml"
R = sp.Rational


def runtime(spec):
    return dataclasses.replace(spec, design=dataclasses.replace(spec.design, runtime_gains=True))


def library(code):
    return bind(load(compile_shared(code.files, f"{code.name}.c")), code.manifest)


@pytest.fixture(scope="module")
def sampled():
    """(spec, Controller, EmittedCode) of the sampled example with runtime gains."""
    spec = runtime(load_spec(SAMPLED))
    ctrl = derive(build_model(spec))
    return spec, ctrl, emit(ctrl)


@pytest.fixture(scope="module")
def chain3():
    """n = 3 (Gamma_3 is 3 x 3) with every modification: eps_inf, D_max, the three sigmas and the width
    of the dead zone (as dead_zone: auto sets it) are gains."""
    spec = with_modifications(chain_spec(3), name="rgchain", **ALL_MODIFICATIONS)
    # the width dead_zone: auto gives (its rule reads the noise, which this spec has not got)
    model = dataclasses.replace(build_model(spec), dead_zone_width=R(1, 20))
    ctrl = derive(with_runtime_gains(model))
    return runtime(spec), ctrl, emit(ctrl)


# --------------------------------------------------------------------------
# 1. the key, the layout, the defaults

def test_spec_key_and_layout(sampled):
    text = SAMPLED.read_text().replace("  preset: sampled", "  runtime_gains: true\n  preset: sampled")
    spec = parse_spec(text)
    assert spec.design.runtime_gains and not load_spec(SAMPLED).design.runtime_gains
    m = build_model(spec)
    names = [g.name for g in m.gains]
    assert names == ["c1", "c2", "Gamma1_1_1", "Gamma2_1_1", "Gamma2_1_2", "Gamma2_2_1", "Gamma2_2_2", "lambda1",
                     "eta", "a", "eps_inf", "D_max"]
    const = build_model(load_spec(SAMPLED))
    assert m.constant().c == const.c and m.constant().Gamma == const.Gamma and m.constant().eps_min == const.eps_min
    assert [g.default for g in m.gains] == [*const.c, const.Gamma[0][0], *const.Gamma[1], *const.lam, const.eta,
                                            const.a, const.eps_min, const.D_max]
    # the symmetric mirror of Gamma_2 is one symbol
    assert m.Gamma[1][0, 1] is m.Gamma[1][1, 0]
    bad = text.replace("runtime_gains: true", "runtime_gains: 3")
    with pytest.raises(SpecError, match=r"design\.runtime_gains.*true or false"):
        parse_spec(bad, source="bad.yaml")


def test_manifest_defaults_are_gains_default(sampled, chain3):
    for _spec, ctrl, code in (sampled, chain3):
        lib = library(code)
        g = lib.as_array(np.zeros(code.sizes["NGAINS"]))
        lib.gains_default(g)
        assert list(g) == code.manifest.gain_defaults() == [float(x.default) for x in ctrl.model.gains]
        assert [s.index for s in code.manifest.gains] == list(range(code.sizes["NGAINS"]))
        assert code.manifest.status["ERR_GAINS"] == 6
    names = [g.name for g in chain3[1].model.gains]
    assert names[-6:] == ["eps_inf", "D_max", "sigma_theta", "sigma_rho", "sigma_D", "dead_zone"]


def test_gains_live_in_the_gain_fields_and_constant_removes_them(chain3):
    """with_runtime_gains puts gain symbols only into GAIN_FIELDS, and constant() (which maps
    over GAIN_FIELDS) leaves none anywhere in the model; every modification in force."""
    from fogen.design.model import GAIN_FIELDS

    m = chain3[1].model
    symbols = {g.symbol for g in m.gains}

    def has_gain(value):
        if isinstance(value, (tuple, list)):
            return any(has_gain(v) for v in value)
        return isinstance(value, sp.Basic) and bool(value.free_symbols & symbols)

    carrying = {f.name for f in dataclasses.fields(m) if f.name != "gains" and has_gain(getattr(m, f.name))}
    assert carrying == set(GAIN_FIELDS)
    const = m.constant()
    assert not [f.name for f in dataclasses.fields(const) if has_gain(getattr(const, f.name))]


def test_constant_build_has_no_gains(sampled):
    code = emit(derive(build_model(load_spec(SAMPLED))))
    assert "gains" not in code.files[f"{code.name}.c"] + code.files[f"{code.name}.h"]
    assert '"gains"' not in code.files[f"{code.name}.json"] and "ERR_GAINS" not in code.manifest.status
    assert code.manifest.gains == ()
    assert len(code.functions) == len(sampled[2].functions)


# --------------------------------------------------------------------------
# 2. set_gains refuses bad gains and keeps the old ones

def _bad_gains(names: list[str], default: list[float]) -> dict[str, list[float]]:
    """label -> a gain vector check_gains must refuse."""
    ix = {n: k for k, n in enumerate(names)}

    def with_(**values):
        v = list(default)
        for name, value in values.items():
            v[ix[name]] = value
        return v

    out = {"nan c1": with_(c1=math.nan), "inf eta": with_(eta=math.inf), "-inf a": with_(a=-math.inf),
           "c2 = 0": with_(c2=0.0), "c1 < 0": with_(c1=-30.0), "lambda1 = 0": with_(lambda1=0.0),
           "eta < 0": with_(eta=-4.0), "a = 0": with_(a=0.0), "eps_inf < 0": with_(eps_inf=-0.1),
           "D_max = 0": with_(D_max=0.0), "Gamma1 = 0": with_(Gamma1_1_1=0.0),
           "Gamma2 not symmetric": with_(Gamma2_1_2=0.5, Gamma2_2_1=0.25),
           "Gamma2 indefinite": with_(Gamma2_1_2=3.0, Gamma2_2_1=3.0),
           "Gamma2 semidefinite": with_(Gamma2_1_1=1.0, Gamma2_2_2=1.0, Gamma2_1_2=1.0, Gamma2_2_1=1.0),
           "Gamma2 negative diagonal": with_(Gamma2_2_2=-2.0)}
    if "sigma_D" in ix:
        out["sigma_D = 0"] = with_(sigma_D=0.0)
    return out


def test_set_gains_refuses_bad_gains_and_keeps_the_old(sampled):
    _spec, ctrl, code = sampled
    lib = library(code)
    names = [g.name for g in ctrl.model.gains]
    default = code.manifest.gain_defaults()
    chosen = list(default)
    chosen[names.index("eta")], chosen[names.index("Gamma2_1_2")], chosen[names.index("Gamma2_2_1")] = 6.0, 0.5, 0.5
    est0 = lib.as_array(np.zeros(code.sizes["NEST"]))
    x = lib.as_array([0.5, -0.5])
    u = lib.as_array([0.0])
    status = code.manifest.status

    def controller():
        c = lib.struct("ctrl")
        assert lib.init(c, code.manifest.h, est0) == status["OK"]
        assert lib.set_gains(c, lib.as_array(chosen)) == status["OK"]
        return c

    def run_steps(c, k0, count):
        out = []
        for k in range(k0, k0 + count):
            x[:] = [0.5 * math.cos(0.3 * k), -0.5 * math.sin(0.2 * k)]
            assert lib.step(c, k * code.manifest.h, x, math.sin(0.01 * k), 0.0, u) == status["OK"]
            out.append(float(u[0]))
        return out

    twin = controller()
    reference = run_steps(twin, 0, 40)
    bad = _bad_gains(names, default)
    assert len(bad) == 15
    c = controller()
    got = run_steps(c, 0, 10)
    for k, (label, vector) in enumerate(bad.items()):
        g = lib.as_array(vector)
        assert lib.check_gains(g) == status["ERR_GAINS"], label
        assert lib.set_gains(c, g) == status["ERR_GAINS"], label
        kept = lib.as_array(np.zeros(len(names)))
        lib.get_gains(c, kept)
        assert list(kept) == chosen, label
    got += run_steps(c, 10, 30)
    assert got == reference                        # bitwise: the refused calls changed nothing
    # the defaults are valid too, and give other samples than the chosen gains
    assert lib.check_gains(lib.as_array(default)) == status["OK"]
    chosen = default
    assert run_steps(controller(), 0, 40) != reference


def test_cholesky_third_pivot(chain3):
    """Gamma_3 (3 x 3) with positive leading 1x1 and 2x2 minors and a negative determinant:
    only the third pivot of the Cholesky factorisation sees it."""
    _spec, ctrl, code = chain3
    lib = library(code)
    names = [g.name for g in ctrl.model.gains]
    default = code.manifest.gain_defaults()

    def gamma3(G):
        v = list(default)
        for j in range(3):
            for k in range(3):
                v[names.index(f"Gamma3_{j + 1}_{k + 1}")] = G[j][k]
        return lib.as_array(v)

    near = [[1.0, 0.9, 0.9], [0.9, 1.0, 0.9], [0.9, 0.9, 1.0]]      # PD (eigenvalues 0.1, 0.1, 2.8)
    bad = [[1.0, 0.9, -0.9], [0.9, 1.0, 0.9], [-0.9, 0.9, 1.0]]     # minors 1, 0.19, det < 0
    assert np.all(np.linalg.eigvalsh(near) > 0) and np.linalg.det(bad) < 0 < np.linalg.det(np.array(bad)[:2, :2])
    assert lib.check_gains(gamma3(near)) == 0
    assert lib.check_gains(gamma3(bad)) == code.manifest.status["ERR_GAINS"]
    for k in ("sigma_theta", "sigma_rho", "sigma_D"):
        v = list(default)
        v[names.index(k)] = 0.0
        assert lib.check_gains(lib.as_array(v)) == code.manifest.status["ERR_GAINS"], k


def test_drivers_refuse_bad_gains(sampled):
    _spec, ctrl, code = sampled
    for mode in ("sampled", "joint"):
        with pytest.raises(FogenError, match="ERR_GAINS"):
            simulate(ctrl, code, t_end=0.1, progress=False, mode=mode, gains={"eta": -1.0})
    with pytest.raises(FogenError, match="no gain"):
        simulate(ctrl, code, t_end=0.1, progress=False, gains={"zeta": 1.0})
    const = derive(build_model(load_spec(SAMPLED)))
    with pytest.raises(FogenError, match="constant gains"):
        simulate(const, emit(const), t_end=0.1, progress=False, gains={"eta": 1.0})


def test_gain_mapping_is_one_rule_for_the_drivers_and_the_api(sampled):
    """A mapping name -> value becomes the same vector for simulate(gains=...) and for
    Controller.set_gains: the others at their defaults (set_gains: in use), an off-diagonal
    Gamma_i entry with its mirror, unless the mirror is given too."""
    _spec, _ctrl, code = sampled
    m = code.manifest
    names = [g.name for g in sorted(m.gains, key=lambda g: g.index)]
    v = m.gain_vector({"eta": 8.0, "Gamma2_1_2": 0.5})
    expected = list(m.gain_defaults())
    expected[names.index("eta")] = 8.0
    expected[names.index("Gamma2_1_2")] = expected[names.index("Gamma2_2_1")] = 0.5
    assert v == expected
    both = m.gain_vector({"Gamma2_1_2": 0.5, "Gamma2_2_1": 0.25})
    assert both[names.index("Gamma2_1_2")] == 0.5 and both[names.index("Gamma2_2_1")] == 0.25
    res = simulate(_ctrl, code, t_end=0.2, progress=False, gains={"Gamma2_1_2": 0.5})   # symmetric: accepted
    assert res.stopped is None


def test_api_controller_gains(sampled):
    b = fogen.build(SAMPLED, runtime_gains=True)
    c = b.controller()
    assert c.gains == c.default_gains() == dict(zip(c.gain_names, b.manifest.gain_defaults()))
    c.set_gains({"eta": 8.0, "Gamma2_1_2": 0.5})
    assert c.gains["eta"] == 8.0 and c.gains["Gamma2_2_1"] == 0.5
    with pytest.raises(FogenError, match="refused"):
        c.set_gains({"Gamma2_1_2": 3.0})
    assert c.gains["Gamma2_1_2"] == 0.5
    with pytest.raises(FogenError, match="constant gains"):
        fogen.build(SAMPLED).controller().set_gains({"eta": 1.0})
    vector = list(c.gains.values())
    for wrong in (vector[:-1], vector + [1.0], 8.0, [vector]):    # a scalar used to be broadcast to every gain
        with pytest.raises(ValueError, match=f"NGAINS = {len(vector)}"):
            c.set_gains(wrong)
    assert list(c.gains.values()) == vector


# --------------------------------------------------------------------------
# 3. runtime vs constant

#: gains G of the comparison: the sampled example with other c, Gamma, lambda, eta and D_max
#: (eps_inf from the auto rule at these values, as the spec reader derives it)
OTHER = {"design.c": [20, 2], "design.Gamma": [1.5, [[3, 0.5], [0.5, 1]]], "design.lambda": [3],
         "design.eta": 6, "design.D_max": 15}


@pytest.fixture(scope="module")
def other_gains():
    """(the constant build generated with OTHER, the runtime build's gain vector for it)."""
    from fogen.frontend.spec import with_overrides

    spec = with_overrides(load_spec(SAMPLED), OTHER)
    const = derive(build_model(spec))
    model = build_model(runtime(spec))
    return const, emit(const), [float(g.default) for g in model.gains]


# The runtime-gain C and the constant-gain C of the same gains differ in rounding only (sympy folds
# the constant design's rationals, e.g. Gamma_1 phi_1 = 2 (-2/5 x1^2) -> -4/5 x1^2). Measured at
# OTHER, 400 samples of the step: max |u_runtime - u_const| / max |u| = 6.6e-16 (200 of 400 u
# bitwise equal; float 2.9e-7); 5 s closed loops, worst column (u) normwise: sampled 2.8e-13,
# joint 1.1e-13 (the states 5e-14 / 2e-14).
STEP_TOL = 1e-14
LOOP_TOL = 1e-11


def _inputs(count: int, h: float):
    """t_k = k h, a measured x(t_k) and r(t_k) (D^alpha r = 0 given: the step takes what it gets)."""
    t = np.arange(count) * h
    x = np.column_stack([0.5 * np.cos(0.7 * t) + 0.1 * np.sin(5 * t), -0.4 * np.sin(0.9 * t)])
    return t, x, np.sin(0.5 * t)


def _replay(lib, code, gains, count=400):
    c = lib.struct("ctrl")
    assert lib.init(c, code.manifest.h, lib.as_array(np.zeros(code.sizes["NEST"]))) == 0
    if gains is not None:
        assert lib.set_gains(c, lib.as_array(gains)) == 0
    u, out = lib.as_array([0.0]), []
    t, x, r = _inputs(count, code.manifest.h)
    for k in range(count):
        assert lib.step(c, float(lib.as_array([k])[0] * lib.as_array([code.manifest.h])[0]),
                        lib.as_array(x[k]), float(r[k]), 0.0, u) == 0
        out.append(float(u[0]))
    return np.array(out)


def test_runtime_at_other_gains_equals_the_constant_build_of_them(sampled, other_gains):
    _spec, _ctrl, code = sampled
    _const_ctrl, const_code, gains = other_gains
    u_rt = _replay(library(code), code, gains)
    u_c = _replay(library(const_code), const_code, None)
    u_default = _replay(library(code), code, None)
    dev = float(np.max(np.abs(u_rt - u_c)) / np.max(np.abs(u_c)))
    assert dev <= STEP_TOL, dev
    assert float(np.max(np.abs(u_default - u_c)) / np.max(np.abs(u_c))) > 1e-3    # the gains matter


@pytest.mark.parametrize("mode", ["sampled", "joint"])
def test_closed_loop_runtime_vs_constant(sampled, other_gains, mode):
    _spec, ctrl, code = sampled
    const_ctrl, const_code, gains = other_gains
    rt = simulate(ctrl, code, t_end=5.0, progress=False, mode=mode, gains=gains)
    c = simulate(const_ctrl, const_code, t_end=5.0, progress=False, mode=mode)
    assert rt.columns == c.columns and rt.data.shape == c.data.shape and not rt.stopped
    dev = np.max(np.abs(rt.data - c.data), axis=0) / np.maximum(np.max(np.abs(c.data), axis=0), 1e-300)
    assert float(np.max(dev)) <= LOOP_TOL, dict(zip(c.columns, dev))
    # at the defaults it is the spec's own constant build
    base = derive(build_model(load_spec(SAMPLED)))
    d0 = simulate(ctrl, code, t_end=5.0, progress=False, mode=mode)
    c0 = simulate(base, emit(base), t_end=5.0, progress=False, mode=mode)
    assert float(np.max(np.abs(d0.data - c0.data) / np.maximum(np.max(np.abs(c0.data), axis=0), 1e-300))) <= LOOP_TOL


@pytest.mark.parametrize("precision", ["double", "float"])
def test_verify_runtime_build(sampled, chain3, precision):
    for (_spec, ctrl, _code), whole in ((sampled, True), (chain3, False)):
        code = emit(ctrl, precision)
        report = verify(ctrl, code, points=25, seed=3)
        # chain3's gains are not designed for its h: its sampled-data verdict is not the subject here
        checks = report.checks if whole else [c for k, c in enumerate(report.checks) if k != 3]
        assert all(c.passed or not c.applicable for c in checks), "\n".join(c.line() for c in report.checks)
        runtime_check = report.checks[-1]
        assert runtime_check.name.startswith("runtime-gain C") and runtime_check.count > 0
        assert runtime_check.worst <= REL_TOL_RUNTIME[precision]
        assert "at the default gains" in report.checks[3].name


def test_verify_samples_random_gains(sampled):
    """The C vs 40-digit check sees gains other than the defaults (the sampler draws them)."""
    from fogen.checks.verify import _Sampler

    _spec, ctrl, _code = sampled
    m = ctrl.model
    pts = [_Sampler(ctrl, 5).point() for _ in range(1)] + [p for s in [_Sampler(ctrl, 6)] for p in
                                                         (s.point(), s.point(), s.point())]
    for g in m.gains:
        values = {pt[g.symbol] for pt in pts}
        assert len(values) > 1, g.name
        if g.rule == "positive":
            assert all(float(g.default) / 2 <= v <= 2 * float(g.default) for v in values)
    for pt in pts:
        G = np.array([[pt[e] for e in row] for row in m.Gamma[1].tolist()])
        assert np.allclose(G, G.T) and np.all(np.linalg.eigvalsh(G) > 0)


# --------------------------------------------------------------------------
# 4. embedded: strict flags, float, memory, QEMU

@pytest.fixture(scope="module")
def sources(sampled, chain3, tmp_path_factory):
    """(key, precision) -> (folder with the files, EmittedCode)."""
    root = tmp_path_factory.mktemp("rg")
    out = {}
    for key, (_s, ctrl, _c) in (("sampled", sampled), ("chain3", chain3)):
        for prec in ("double", "float"):
            code = emit(ctrl, prec)
            d = root / f"{key}-{prec}"
            d.mkdir()
            for name, text in code.files.items():
                (d / name).write_text(text)
            out[(key, prec)] = (d, code)
    return out


@pytest.mark.parametrize("compiler", ["gcc", "clang", "g++", pytest.param("arm-none-eabi-gcc", marks=pytest.mark.target)])
def test_warning_clean(compiler, sources, tmp_path):
    if compiler == "arm-none-eabi-gcc":
        require_toolchain()
    elif run(["which", COMPILERS[compiler][0]]).returncode != 0:
        pytest.skip(f"{compiler} not installed")

    def one(item):
        (key, prec), (d, code) = item
        results = []
        for defines in ([], [f"-D{code.name.upper()}_NO_SIM"]):
            obj = tmp_path / f"{key}-{prec}-{len(defines)}.o"
            p = run([*COMPILERS[compiler], *defines, "-c", d / f"{code.name}.c", "-o", obj])
            results.append((key, prec, defines, p.returncode, (p.stdout + p.stderr).strip()))
        return results

    bad = [r for rs in parallel(one, sorted(sources.items())) for r in rs if r[3] or r[4]]
    assert not bad, bad


def _objects(sources, out, flags, nm):
    def one(item):
        (key, prec), (d, code) = item
        obj = out / f"{key}-{prec}.o"
        p = run([*flags, "-fstack-usage", "-fcallgraph-info=su", "-c", d / f"{code.name}.c", "-o", obj])
        assert p.returncode == 0 and not p.stderr, p.stderr
        return (key, prec), (obj, code, nm)

    return dict(parallel(one, sorted(sources.items())))


def _memory(objects):
    bad = {}
    for key, (obj, code, nm) in objects.items():
        fns = [f"{code.name}_{f}" for f in public_functions(code)]
        assert {f"{code.name}_set_gains", f"{code.name}_check_gains"} <= set(fns)
        if v := memory_violations(obj, code.name, nm, fns):
            bad[key] = v
    assert not bad, bad


def test_memory_host(sources, tmp_path):
    _memory(_objects(sources, tmp_path, [*COMPILERS["gcc"], "-Wvla"], "nm"))


@pytest.mark.target
def test_memory_and_float_cm4(sources, tmp_path):
    require_toolchain()
    objects = _objects(sources, tmp_path, [*COMPILERS["arm-none-eabi-gcc"], "-Wvla"], target.CROSS_NM)
    _memory(objects)
    for (key, prec), (obj, _code, _nm) in objects.items():
        helpers = target.undefined_double_helpers(obj)
        assert (helpers == []) if prec == "float" else ({"__aeabi_dmul", "__aeabi_dadd"} <= set(helpers)), \
            (key, prec, helpers)


PROGRAM = r"""/* {name}: set_gains on the target, then {n} samples of {name}_step. */
#include <stdint.h>
#include "fogen_target.h"
#include "{name}.h"

#define NS {n}
static const {name}_real GOOD[{NAME}_NGAINS] = {{ {good} }};
static const {name}_real BAD[{nbad}][{NAME}_NGAINS] = {{ {bad} }};
static const {name}_real X[NS][{NAME}_NX] = {{ {x} }};
static const {name}_real R[NS] = {{ {r} }};
static {name}_ctrl ctrl;

int main(void) {{
    {name}_gains g, back;
    {name}_real est0[{NAME}_NEST] = {{ 0 }};
    {name}_real u = 0;
    char label[32];
    int k, j, refused = 0, kept = 1;
    if ({name}_init(&ctrl, {NAME}_H, est0) != {NAME}_OK) {{
        return 3;
    }}
    for (j = 0; j < {NAME}_NGAINS; ++j) {{
        g.v[j] = GOOD[j];
    }}
    if ({name}_set_gains(&ctrl, &g) != {NAME}_OK) {{
        return 4;
    }}
    for (k = 0; k < {nbad}; ++k) {{
        for (j = 0; j < {NAME}_NGAINS; ++j) {{
            g.v[j] = BAD[k][j];
        }}
        refused += {name}_set_gains(&ctrl, &g) == {NAME}_ERR_GAINS;
        {name}_get_gains(&ctrl, &back);
        for (j = 0; j < {NAME}_NGAINS; ++j) {{
            kept &= back.v[j] == GOOD[j];
        }}
    }}
    for (k = 0; k < NS; ++k) {{
        if ({name}_step(&ctrl, ({name}_real)k * {NAME}_H, X[k], R[k], {zero}, &u) != {NAME}_OK) {{
            return 5;
        }}
        snprintf(label, sizeof label, "u.%d", k);
        {print}(label, u);
    }}
    fgt_print_int("refused", (long)refused);
    fgt_print_int("kept", (long)kept);
    return 0;
}}
"""


def _hex(v: float, precision: str) -> str:
    if math.isnan(v):
        return "(0.0f / 0.0f)" if precision == "float" else "(0.0 / 0.0)"
    if math.isinf(v):
        return ("-" if v < 0 else "") + ("(1.0f / 0.0f)" if precision == "float" else "(1.0 / 0.0)")
    return (float(np.float32(v)).hex() + "f") if precision == "float" else float(v).hex()


def _program(code, good, bad, n=200):
    prec = code.precision
    row = lambda vals: ", ".join(_hex(v, prec) for v in vals)     # noqa: E731
    t, x, r = _inputs(n, code.manifest.h)
    finite_bad = [v for v in bad if all(math.isfinite(e) for e in v)]   # static initialisers: no 0/0
    return PROGRAM.format(name=code.name, NAME=code.name.upper(), n=n, good=row(good), nbad=len(finite_bad),
                          bad=", ".join("{" + row(v) + "}" for v in finite_bad),
                          x=", ".join("{" + row(v) + "}" for v in x), r=row(r),
                          zero="0.0f" if prec == "float" else "0.0",
                          print="fgt_print_f64" if prec == "double" else "fgt_print_f32"), len(finite_bad)


@pytest.mark.target
@pytest.mark.parametrize("precision", ["double", "float"])
def test_runtime_gains_on_target(sources, other_gains, precision, tmp_path):
    require_toolchain()
    d, code = sources[("sampled", precision)]
    _c, _cc, good = other_gains
    names = [g.name for g in code.manifest.gains]
    src, nbad = _program(code, good, list(_bad_gains(names, good).values()))
    (tmp_path / "main.c").write_text(src)
    extra = ["-Werror", "-Wdouble-promotion", "-Wconversion", "-Wshadow"]
    elf = target.cross_compile([tmp_path / "main.c", d / f"{code.name}.c"], [d], tmp_path / "app.elf",
                               extra_cflags=extra)
    exe = target.host_compile([tmp_path / "main.c", d / f"{code.name}.c"], [d], tmp_path / "app_host",
                              extra_cflags=["-Werror"])
    on_target, on_host = target.run_qemu(elf, timeout=120), target.run_host(exe, timeout=60)
    assert on_target.exit_status == 0 and on_host.exit_status == 0, (on_target.stdout[-500:], on_host.stdout[-500:])
    tv, hv = target.parse_values(on_target.stdout), target.parse_values(on_host.stdout)
    assert tv["refused"].value == hv["refused"].value == nbad and tv["kept"].value == hv["kept"].value == 1
    ut = np.array([tv[f"u.{k}"].value for k in range(200)])
    uh = np.array([hv[f"u.{k}"].value for k in range(200)])
    assert np.all(np.isfinite(ut))
    # the bounds of tests/test_embedded_step.py (target vs host: libm differences only)
    bound = 1e-12 if precision == "double" else 2e-6
    assert float(np.max(np.abs(ut - uh)) / np.max(np.abs(uh))) <= bound
    # and the host program is the binding's replay at the same gains
    lib = library(code)
    ref = _replay(lib, code, good, 200)
    assert float(np.max(np.abs(uh - ref)) / np.max(np.abs(ref))) <= (1e-15 if precision == "double" else 1e-6)


def test_cli_build_and_verify_runtime_gains(tmp_path):
    import json
    import os
    import subprocess
    import sys

    from support.helpers import ROOT

    def fogen_cli(*args):
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        return subprocess.run([sys.executable, "-m", "fogen", *map(str, args)], cwd=tmp_path, capture_output=True,
                              text=True, env=env, timeout=600)

    out = tmp_path / "rt"
    res = fogen_cli("build", SAMPLED, "--runtime-gains", "-o", out, "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["runtime_gains"] is True
    manifest = json.loads((out / "paper_second_order_sampled.json").read_text())
    assert [g["name"] for g in manifest["gains"]][:2] == ["c1", "c2"]
    make = subprocess.run(["make", "-C", str(out)], capture_output=True, text=True)
    assert make.returncode == 0, make.stderr
    # the same spec without the option: another build (the stamp differs), constant gains
    plain = fogen_cli("build", SAMPLED, "-o", out)
    assert plain.returncode == 0 and "up to date" not in plain.stdout
    assert "gains" not in json.loads((out / "paper_second_order_sampled.json").read_text())
    res = fogen_cli("verify", SAMPLED, "--runtime-gains", "--points", 10, "--json")
    assert res.returncode == 0, res.stdout + res.stderr
    checks = json.loads(res.stdout)["checks"]
    assert len(checks) == 6 and all(c["passed"] for c in checks)
    assert checks[-2]["name"].startswith("runtime-gain C at the default gains")
    assert checks[-1]["name"].startswith("closed-loop run") and checks[-1]["status"] == "warn"
    assert "does not return to the region" in checks[-1]["message"]         # the guard, from 2 corners

"""Embedded-grade C: the emitted expression functions (<name>_control,
<name>_adaptive_law, <name>_errors, <name>_plant_rhs).

1. warning-clean under gcc, clang, g++ (as C++) and arm-none-eabi-gcc with
   the strict warning set, both precisions; the header works from C++;
2. float-clean: no double literal, libm call or soft-double helper in the
   float build (and no float in the double build);
3. memory: no heap, no VLA/alloca, no mutable statics, no recursion, every
   external symbol carries the spec prefix;
4. target = host: Cortex-M4F on QEMU agrees with the host build at fixed
   input points; float vs double deviation measured;
5. fogen.checks.report.build_report / format_report.

Tests marked ``target`` need arm-none-eabi-gcc and qemu-system-arm; they skip
without them unless FOGEN_REQUIRE_TARGET=1 (see test_target.py).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from support import qemu as target
from support.helpers import (ALL_MODIFICATIONS, COMPILERS, MATH_FUNCTIONS, chain_spec, make_spec, memory_violations,
                             parallel, require_toolchain, run, with_modifications)
from fogen.toolchain.compilers import CXX_WARNINGS, WARNINGS
from fogen.codegen.binding import open_library
from fogen.design.derive import derive
from fogen.codegen.emit import emit
from fogen.design.model import build_model
from fogen.checks.report import build_report, find_cycle, format_report, public_functions
from fogen.core.symbols import states


PRECISIONS = ("double", "float")
JOBS = max(2, os.cpu_count() or 2)

# --------------------------------------------------------------------------
# the controllers under test


def _specs():
    x = states(3)
    chain2 = chain_spec(2)
    vec = make_spec(
        [[x[0], sp.sin(x[0])],
         [x[0] * x[1], sp.cos(x[1]), x[1] ** 3 / (1 + x[0] ** 2)],
         [sp.exp(-x[2] ** 2) * x[1]]],
        g=sp.Rational(5, 2) + sp.sin(x[0] * x[2]), name="vecphi",
        c=[3, 2, 2], Gamma=[2, 1, sp.Rational(1, 2)], lam=[1, 2], eta=2, a=sp.Rational(1, 2))
    return {
        "chain2": chain2,
        "chain4": chain_spec(4),
        "vecphi": vec,
        "robsign": dataclasses.replace(chain_spec(2, robust="sign"), name="robsign"),
        "robatan": dataclasses.replace(chain_spec(2, robust="atan10"), name="robatan"),
        "epsmin": dataclasses.replace(chain_spec(2, eps_min=sp.Rational(1, 1000)), name="epsmin"),
        # every deployable modification (docs/method.md#deployable-modifications)
        "allmods": with_modifications(chain_spec(3), name="allmods", **ALL_MODIFICATIONS),
    }


@pytest.fixture(scope="module")
def controllers():
    return {k: derive(build_model(s)) for k, s in _specs().items()}


@pytest.fixture(scope="module")
def sources(controllers, tmp_path_factory):
    """(spec, precision) -> (directory holding <name>.c/.h, EmittedCode)."""
    root = tmp_path_factory.mktemp("emitted")
    out = {}
    for key, ctrl in controllers.items():
        for prec in PRECISIONS:
            code = emit(ctrl, prec)
            assert code.precision == prec
            d = root / f"{key}-{prec}"
            d.mkdir()
            for name, text in code.files.items():
                (d / name).write_text(text)
            out[(key, prec)] = (d, code)
    return out








# --------------------------------------------------------------------------
# 1. warning-clean






def _need_compiler(name: str) -> None:
    if name == "arm-none-eabi-gcc":
        require_toolchain()
    elif shutil.which(COMPILERS[name][0]) is None:
        pytest.skip(f"{COMPILERS[name][0]} not installed")


def _compile_all(flags, sources, out_dir: Path):
    """Compile every emitted .c with `flags`; returns [(key, returncode, output)]."""
    def one(item):
        (key, prec), (d, code) = item
        obj = out_dir / f"{key}-{prec}.o"
        p = run([*flags, "-c", d / f"{code.name}.c", "-o", obj])
        return (key, prec), p.returncode, (p.stdout + p.stderr).strip()
    return parallel(one, sorted(sources.items()))


@pytest.mark.parametrize("compiler", [
    "gcc", "clang", "g++", pytest.param("arm-none-eabi-gcc", marks=pytest.mark.target)])
def test_warning_clean(compiler, sources, tmp_path):
    _need_compiler(compiler)
    results = _compile_all(COMPILERS[compiler], sources, tmp_path)
    assert len(results) == 2 * len(_specs())
    bad = [f"--- {key} {prec}: exit {rc}\n{out}" for (key, prec), rc, out in results if rc or out]
    assert not bad, f"{' '.join(COMPILERS[compiler])}\n" + "\n".join(bad)


def test_warning_set_catches_promotion(tmp_path):
    """The flag set is not a no-op: a double literal in float code fails."""
    src = tmp_path / "bad.c"
    src.write_text("float half(float x);\nfloat half(float x) { return x * 0.5; }\n")
    p = run([*COMPILERS["gcc"], "-c", src, "-o", tmp_path / "bad.o"])
    assert p.returncode != 0 and "conversion" in p.stderr


CXX_MAIN = r"""
#include <cstdio>
#include "{name}.h"

int main() {{
    const {name}_real x[{NAME}_NX] = {{ {xs} }};
    {name}_real est[{NAME}_NEST] = {{}};
    {name}_real work[{NAME}_WORK_SIZE];
    {name}_real u = 0;
    {name}_real dest[{NAME}_NEST];
    for (int k = 0; k < {NAME}_NEST; ++k) est[k] = static_cast<{name}_real>(0.25 * (k - 2));
    {name}_control(static_cast<{name}_real>(0.5), x, static_cast<{name}_real>(0.25),
                   static_cast<{name}_real>(-0.125), est, &u, work);
    {name}_adaptive_law(static_cast<{name}_real>(0.5), x, static_cast<{name}_real>(0.25),
                        static_cast<{name}_real>(-0.125), est, dest, work);
    std::printf("%a %a\n", static_cast<double>(u), static_cast<double>(dest[{NAME}_NEST - 1]));
    return 0;
}}
"""


@pytest.mark.parametrize("precision", PRECISIONS)
def test_header_works_from_cpp(precision, sources, tmp_path):
    """A C++ translation unit includes the header and links with the C object."""
    for tool in ("gcc", "g++"):
        _need_compiler(tool)
    d, code = sources[("chain2", precision)]
    name, NAME = code.name, code.name.upper()
    (tmp_path / "main.cpp").write_text(CXX_MAIN.format(name=name, NAME=NAME, xs="0.5, -0.25" if precision == "double"
                                                         else "0.5f, -0.25f"))
    steps = [
        [*COMPILERS["gcc"], "-c", d / f"{name}.c", "-o", tmp_path / "ctrl.o"],
        ["g++", "-std=c++11", "-O2", *WARNINGS, *CXX_WARNINGS, f"-I{d}", "-c", tmp_path / "main.cpp",
         "-o", tmp_path / "main.o"],
        ["g++", tmp_path / "main.o", tmp_path / "ctrl.o", "-lm", "-o", tmp_path / "main"],
        [tmp_path / "main"],
    ]
    for cmd in steps:
        p = run(cmd)
        assert p.returncode == 0 and not p.stderr, f"{' '.join(map(str, cmd))}\n{p.stdout}{p.stderr}"
    u_cpp, last_cpp = (float.fromhex(v) for v in p.stdout.split())

    fns = open_library(code)
    x = [0.5, -0.25]
    est = [0.25 * (k - 2) for k in range(code.sizes["NEST"])]
    (u,) = fns.evaluate("control", 0.5, x, 0.25, -0.125, est)
    (dest,) = fns.evaluate("adaptive_law", 0.5, x, 0.25, -0.125, est)
    assert math.isfinite(u_cpp) and u_cpp != 0.0
    assert u_cpp == pytest.approx(float(u[0]), rel=1e-15 if precision == "double" else 1e-6)
    assert last_cpp == pytest.approx(float(dest[-1]), rel=1e-15 if precision == "double" else 1e-6)


# --------------------------------------------------------------------------
# 2. float-clean

_COMMENTS = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
# decimal floating literals (1.5, 2., 2e-3, 1.5e+10) and hex ones (0x1.8p+1), with their suffix
_DEC_FLOAT = re.compile(
    r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)([fFlL]?)(?![\w.])")
_HEX_FLOAT = re.compile(r"(?<![\w.])(0[xX][0-9a-fA-F]*\.?[0-9a-fA-F]*[pP][+-]?\d+)([fFlL]?)(?![\w.])")
_LIBM = {suffix: re.compile(r"\b(" + "|".join(f + suffix for f in MATH_FUNCTIONS) + r")\s*\(")
         for suffix in ("", "f", "l")}


def code_text(text: str) -> str:
    """C text without comments (the banner holds version numbers like 0.1.0)."""
    return _COMMENTS.sub(" ", text)


def precision_violations(text: str, precision: str) -> list[str]:
    """Everything in C `text` that does not belong in a `precision` build."""
    text = code_text(text)
    bad = []
    for rx in (_DEC_FLOAT, _HEX_FLOAT):
        for m in rx.finditer(text):
            suffix = m.group(2)
            if precision == "float" and suffix not in ("f", "F"):
                bad.append(f"literal without f suffix: {m.group(0)}")
            if precision == "double" and suffix:
                bad.append(f"suffixed literal in double build: {m.group(0)}")
    wrong_libm = ("", "l") if precision == "float" else ("f", "l")
    for suffix in wrong_libm:
        bad += [f"libm call {m.group(1)}()" for m in _LIBM[suffix].finditer(text)]
    other = "double" if precision == "float" else "float"
    bad += [f"type {other}" for _ in re.finditer(rf"\b{other}\b", text)]
    bad += [f"macro {m.group(0)}" for m in re.finditer(r"\b(HUGE_VAL[FL]?|INFINITY|NAN)\b", text)]
    return bad


def test_precision_checker_can_fail():
    assert precision_violations("y = 1.5f * x; z = sinf(y); /* 2.0 sin( */", "float") == []
    assert precision_violations("y = 1.5 * x;", "float") == ["literal without f suffix: 1.5"]
    assert precision_violations("y = 2e-3f + x;", "float") == []
    assert precision_violations("y = 2e-3 + x;", "float") == ["literal without f suffix: 2e-3"]
    assert precision_violations("y = 2.f;", "float") == []
    assert precision_violations("y = 0x1.8p+1;", "float") == ["literal without f suffix: 0x1.8p+1"]
    assert precision_violations("y = exp(x);", "float") == ["libm call exp()"]
    assert precision_violations("y = hypot (x, y);", "float") == ["libm call hypot()"]
    assert precision_violations("y = fmax(x, y) + sqrtl(x);", "float") == \
        ["libm call fmax()", "libm call sqrtl()"]
    assert precision_violations("double y = x;", "float") == ["type double"]
    assert precision_violations("y = 1.5f; z = sqrtf(x);", "double") == \
        ["suffixed literal in double build: 1.5f", "libm call sqrtf()"]
    assert precision_violations("w[10] = x1e5 + work[3] * 1.0e-300;", "double") == []


@pytest.mark.parametrize("precision", PRECISIONS)
def test_source_is_precision_clean(precision, sources):
    bad = {}
    n_literals = 0
    for (key, prec), (d, code) in sources.items():
        if prec != precision:
            continue
        text = code.files[f"{code.name}.c"] + code.files[f"{code.name}.h"]
        n_literals += len(_DEC_FLOAT.findall(code_text(text)))
        if v := precision_violations(text, precision):
            bad[key] = sorted(set(v))
    assert not bad, bad
    assert n_literals > 50   # the check looked at something


@pytest.fixture(scope="module")
def cm4_objects(sources, tmp_path_factory):
    """(spec, precision) -> Cortex-M4F object (with .su and .ci next to it)."""
    require_toolchain()
    out = tmp_path_factory.mktemp("cm4")
    return _objects(sources, out, [*COMPILERS["arm-none-eabi-gcc"], "-Wvla"],
                    target.CROSS_NM)


@pytest.fixture(scope="module")
def host_objects(sources, tmp_path_factory):
    out = tmp_path_factory.mktemp("host")
    return _objects(sources, out, [*COMPILERS["gcc"], "-Wvla"], "nm")


def _objects(sources, out: Path, flags, nm: str):
    flags = [*flags, "-fstack-usage", "-fcallgraph-info=su"]
    results = _compile_all(flags, sources, out)
    bad = [f"{key} {prec}: {o}" for (key, prec), rc, o in results if rc or o]
    assert not bad, "\n".join(bad)
    return {key: (out / f"{key[0]}-{key[1]}.o", sources[key][1], nm) for key in sources}


@pytest.mark.target
def test_cm4_float_object_has_no_double_helpers(cm4_objects):
    for (key, prec), (obj, code, _) in sorted(cm4_objects.items()):
        helpers = target.undefined_double_helpers(obj)
        if prec == "float":
            assert helpers == [], (key, helpers)
        else:
            # the checker sees soft-double arithmetic when there is some
            assert {"__aeabi_dmul", "__aeabi_dadd"} <= set(helpers), (key, helpers)


# --------------------------------------------------------------------------
# 3. memory: no heap, no VLA, no mutable statics, no recursion, prefixed symbols

@pytest.fixture
def bad_object(tmp_path):
    """One object with every violation memory_violations knows."""
    src = tmp_path / "bad.c"
    src.write_text(r"""
#include <stdlib.h>
void bad_f(int n, double *out);
void helper(int n);
static int counter;
int bad_shared = 3;
void helper(int n) { double x; if (n > 1) bad_f(n - 2, &x); }
void bad_f(int n, double *out) {
    double tmp[n];
    double *p = malloc(sizeof(double));
    ++counter;
    tmp[0] = 1.0;
    if (n > 0) bad_f(n - 1, out);
    *out = tmp[0] + (double)counter + (double)bad_shared + p[0];
    free(p);
    helper(n);
}
""")
    obj = tmp_path / "bad.o"
    p = run(["gcc", "-std=c99", "-O0", "-fstack-usage", "-fcallgraph-info=su", "-c", src, "-o", obj])
    assert p.returncode == 0, p.stderr
    return obj


def test_memory_checker_can_fail(bad_object, tmp_path):
    bad = memory_violations(bad_object, "bad", "nm", ["bad_f", "bad_missing"])
    text = "\n".join(bad)
    for needle in ("heap/alloca reference malloc", "heap/alloca reference free",
                   "mutable static counter", "mutable static bad_shared",
                   "external symbol helper lacks the prefix", "no stack usage for bad_missing",
                   "dynamic stack frame in bad_f", "recursion "):
        assert needle in text, text
    # and -Wvla rejects the VLA
    p = run(["gcc", "-std=c99", "-Wvla", "-Werror", "-c", bad_object.with_suffix(".c"),
             "-o", tmp_path / "x.o"])
    assert p.returncode != 0 and "variable length array" in p.stderr


def _check_memory(objects):
    bad = {}
    for (key, prec), (obj, code, nm) in sorted(objects.items()):
        fns = [f"{code.name}_{f}" for f in public_functions(code)]
        if v := memory_violations(obj, code.name, nm, fns):
            bad[(key, prec)] = v
        sections = _size(obj, "size" if nm == "nm" else target.CROSS_SIZE)
        assert sections["text"] > 0 and sections["data"] == 0 and sections["bss"] == 0, (key, prec, sections)
    assert not bad, bad


def _size(obj: Path, tool: str) -> dict[str, int]:
    p = run([tool, "-B", "-d", obj])
    assert p.returncode == 0, p.stderr
    text, data, bss = p.stdout.splitlines()[1].split()[:3]
    return {"text": int(text), "data": int(data), "bss": int(bss)}


def test_memory_host(host_objects):
    _check_memory(host_objects)


@pytest.mark.target
def test_memory_cm4(cm4_objects):
    _check_memory(cm4_objects)


def test_source_is_straight_line(sources):
    """The expression functions: no loops or branch statements, no static variables,
    no recursion in the C text (locals only: every intermediate is a const local).
    (The integrator and step that follow them loop over fixed-size arrays; their
    memory checks are the object-level ones above.)"""
    for (key, prec), (d, code) in sources.items():
        body = code_text(code.files[f"{code.name}.c"].split("Fixed-memory fractional integrator")[0])
        assert not re.search(r"\b(for|while|do|goto|switch|if|malloc|alloca)\b", body), key
        assert not re.search(r"\bstatic\b(?!\s+(?:inline\s+)?void\b)", body), key
        heads = re.findall(r"^(?:static\s+)?void\s+(\w+)\(", body, re.M)
        api = {f"{code.name}_{f}" for f in ("control_law", "control", "adaptive_law", "errors", "plant_rhs")}
        assert api <= set(heads), (key, heads)
        # no function of this section calls one defined after it (no recursion possible)
        for k, f in enumerate(heads):
            start = body.index(f"{f}(")
            end = body.index(f"{heads[k + 1]}(") if k + 1 < len(heads) else len(body)
            assert not [g for g in heads[k:] if re.search(rf"\b{g}\(", body[start + len(f):end])], (key, f)


def test_cycle_finder():
    assert find_cycle({"a": ("b",), "b": ("c",), "c": ()}) is None
    assert find_cycle({"a": ("b",), "b": ("a",)}) == ["a", "b", "a"]
    assert find_cycle({"a": ("a",)}) == ["a", "a"]
    assert find_cycle({"w": ("x", "y"), "x": ("y",), "y": ()}) is None


# --------------------------------------------------------------------------
# 4. target = host at fixed input points

N_POINTS = 50

PROGRAM = r"""/* {name}: evaluate control and adaptive_law at fixed points. */
#include <stdint.h>
#include "fogen_target.h"
#include "{name}.h"

#define NPTS {npts}

static const {name}_real T[NPTS] = {{ {t} }};
static const {name}_real X[NPTS][{NAME}_NX] = {{ {x} }};
static const {name}_real R[NPTS] = {{ {r} }};
static const {name}_real DR[NPTS] = {{ {dr} }};
static const {name}_real EST[NPTS][{NAME}_NEST] = {{ {est} }};

#ifdef FGT_BARE_METAL
/* Stack used by one call, callees (libm, soft-double helpers) included:
 * paint the free stack below SP, call, find the deepest overwritten word. */
extern uint32_t __stack_limit__[];
#define PAINT 0xC0FFEE11u
static inline uintptr_t current_sp(void) {{
    uintptr_t sp;
    __asm__ volatile ("mov %0, sp" : "=r"(sp));
    return sp;
}}
#define MEASURE(max, call) do {{ \
    uintptr_t sp_ = current_sp(); \
    for (volatile uint32_t *p_ = __stack_limit__; (uintptr_t)p_ < sp_; ++p_) *p_ = PAINT; \
    call; \
    const volatile uint32_t *q_ = __stack_limit__; \
    while ((uintptr_t)q_ < sp_ && *q_ == PAINT) ++q_; \
    if ((uint32_t)(sp_ - (uintptr_t)q_) > (max)) (max) = (uint32_t)(sp_ - (uintptr_t)q_); \
}} while (0)
#else
#define MEASURE(max, call) do {{ (void)(max); call; }} while (0)
#endif

int main(void) {{
    {name}_real work[{NAME}_WORK_SIZE];
    {name}_real u;
    {name}_real dest[{NAME}_NEST];
    char label[32];
    uint32_t stack_control = 0, stack_law = 0;
    for (int k = 0; k < NPTS; ++k) {{
        MEASURE(stack_control, {name}_control(T[k], X[k], R[k], DR[k], EST[k], &u, work));
        snprintf(label, sizeof label, "u.%d", k);
        {print}(label, u);
        MEASURE(stack_law, {name}_adaptive_law(T[k], X[k], R[k], DR[k], EST[k], dest, work));
        for (int j = 0; j < {NAME}_NEST; ++j) {{
            snprintf(label, sizeof label, "dest.%d.%d", k, j);
            {print}(label, dest[j]);
        }}
    }}
    fgt_print_int("stack.control", (long)stack_control);
    fgt_print_int("stack.adaptive_law", (long)stack_law);
    return 0;
}}
"""


def input_points(code, n=N_POINTS, seed=20240601):
    """Fixed points, float32-representable (the float and double builds see the same inputs)."""
    rng = np.random.default_rng(seed)
    nx, nest = code.sizes["NX"], code.sizes["NEST"]

    def f32(a):
        return np.asarray(a, dtype=np.float32).astype(np.float64)

    return {
        "t": f32(rng.uniform(0.0, 4.0, n)),
        "x": f32(rng.uniform(-1.5, 1.5, (n, nx))),
        "r": f32(rng.uniform(-1.0, 1.0, n)),
        "dr": f32(rng.uniform(-1.0, 1.0, n)),
        "est": f32(rng.uniform(-2.0, 2.0, (n, nest))),
    }


def c_literal(v: float, precision: str) -> str:
    """Hex-exact C literal (v is float32-representable)."""
    return float(v).hex() + ("f" if precision == "float" else "")


def program_source(code, points) -> str:
    prec = code.precision

    def row(vals):
        return ", ".join(c_literal(v, prec) for v in vals)

    return PROGRAM.format(
        name=code.name, NAME=code.name.upper(), npts=len(points["t"]),
        t=row(points["t"]), r=row(points["r"]), dr=row(points["dr"]),
        x=", ".join("{" + row(v) + "}" for v in points["x"]),
        est=", ".join("{" + row(v) + "}" for v in points["est"]),
        print="fgt_print_f64" if prec == "double" else "fgt_print_f32",
    )


def _results(values) -> dict[str, np.ndarray]:
    """{"u": (N,), "dest": (N, NEST)} from the FGT lines."""
    n = 1 + max(int(k.split(".")[1]) for k in values if k.startswith("u."))
    nest = 1 + max(int(k.split(".")[2]) for k in values if k.startswith("dest."))
    u = np.array([values[f"u.{k}"].value for k in range(n)])
    dest = np.array([[values[f"dest.{k}.{j}"].value for j in range(nest)] for k in range(n)])
    return {"u": u, "dest": dest}


def rel_dev(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max(|b|, 1e-300), elementwise."""
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def norm_dev(a: np.ndarray, b: np.ndarray) -> float:
    """max over points of ||a - b||_inf / ||b||_inf (per-point vector norm)."""
    a2, b2 = np.atleast_2d(a.T).T, np.atleast_2d(b.T).T
    return float(np.max(np.max(np.abs(a2 - b2), axis=1) / np.max(np.abs(b2), axis=1)))


QEMU_SPECS = ("chain2", "vecphi")
# Measured with gcc 12.2 + glibc (host) and arm-none-eabi-gcc 12.2.1 + newlib-nano
# libm (target) at the 50 points of input_points(); the bounds allow ~10x.
# double, target vs host: max rel 3.7e-16 (2 ulp, libm)     -> bound 1e-12 (brief)
DOUBLE_TARGET_HOST_REL = 1e-12
# float, target vs host float build: max rel 4.2e-7 (6 ulp)  -> bound 4e-6
FLOAT_TARGET_HOST_REL = 4e-6
# float build vs double build (host and target alike): normwise max 7.2e-7
# (u: 7.2e-7; dest: 6.2e-7 normwise, 5.3e-6 elementwise)    -> bound 1e-5 normwise
FLOAT_VS_DOUBLE_NORM = 1e-5


@pytest.fixture(scope="module")
def qemu_runs(sources, tmp_path_factory):
    """(spec, precision) -> {"target": results, "host": results, "stack": {...}}."""
    require_toolchain()
    root = tmp_path_factory.mktemp("qemu")

    def one(key):
        d, code = sources[key]
        w = root / f"{key[0]}-{key[1]}"
        w.mkdir()
        src = w / "points.c"
        src.write_text(program_source(code, input_points(code)))
        # the emitted file with the strict warning set on the target too
        elf = target.cross_compile([src, d / f"{code.name}.c"], [d], w / "app.elf",
                                   extra_cflags=["-Werror", "-Wdouble-promotion", "-Wconversion"])
        exe = target.host_compile([src, d / f"{code.name}.c"], [d], w / "app_host")
        on_target = target.run_qemu(elf, timeout=20)
        on_host = target.run_host(exe, timeout=20)
        assert on_target.exit_status == 0, on_target.stderr
        assert on_host.exit_status == 0, on_host.stderr
        tv, hv = target.parse_values(on_target.stdout), target.parse_values(on_host.stdout)
        stack = {k.split(".", 1)[1]: tv.pop(k).value for k in list(tv) if k.startswith("stack.")}
        for k in [k for k in hv if k.startswith("stack.")]:
            hv.pop(k)
        assert tv.keys() == hv.keys()
        ulps = max(target.ulp_distance(tv[k], hv[k]) for k in tv)
        return key, {"target": _results(tv), "host": _results(hv), "stack": stack, "ulps": ulps,
                     "frames": target.stack_usage(target.build_dir_for(elf))}

    keys = [(s, p) for s in QEMU_SPECS for p in PRECISIONS]
    return dict(parallel(one, keys))


@pytest.mark.target
def test_target_matches_host(qemu_runs, sources):
    lines = []
    for (key, prec), run_ in sorted(qemu_runs.items()):
        tr, hr = run_["target"], run_["host"]
        n_nest = sources[(key, prec)][1].sizes["NEST"]
        assert tr["u"].shape == (N_POINTS,) and tr["dest"].shape == (N_POINTS, n_nest)
        for out in ("u", "dest"):
            assert np.all(np.isfinite(tr[out])) and np.all(np.isfinite(hr[out])), (key, prec, out)
        dev = max(rel_dev(tr[o], hr[o]) for o in ("u", "dest"))
        lines.append(f"{key} {prec}: target vs host max rel {dev:.3g}, max {run_['ulps']} ulp")
        bound = DOUBLE_TARGET_HOST_REL if prec == "double" else FLOAT_TARGET_HOST_REL
        assert dev <= bound, (key, prec, dev)
        # the measured stack covers the function's own frame (callees come on top)
        for fn in ("control", "adaptive_law"):
            frame = run_["frames"][f"{sources[(key, prec)][1].name}_{fn}"]
            assert frame <= run_["stack"][fn] < 4096, (key, prec, fn, frame, run_["stack"])
        lines.append(f"{key} {prec}: stack incl. callees {run_['stack']}")
    print("\n" + "\n".join(lines))


@pytest.mark.target
def test_float_build_vs_double_build(qemu_runs):
    lines = []
    for key in QEMU_SPECS:
        for where in ("host", "target"):
            f, d = qemu_runs[(key, "float")][where], qemu_runs[(key, "double")][where]
            for out in ("u", "dest"):
                nd, rd = norm_dev(f[out], d[out]), rel_dev(f[out], d[out])
                lines.append(f"{key} {where} {out}: float vs double normwise {nd:.3g}, "
                             f"elementwise {rd:.3g}")
                assert nd <= FLOAT_VS_DOUBLE_NORM, (key, where, out, nd)
    print("\n" + "\n".join(lines))


# --------------------------------------------------------------------------
# 5. the size report


def _check_report(rep, code, targets):
    assert rep.name == code.name
    assert {"control", "adaptive_law", "errors", "plant_rhs"} <= set(rep.functions)
    assert {f.name for f in code.functions} <= set(rep.functions)
    assert rep.work_size == code.sizes["WORK_SIZE"]
    assert rep.work_bytes == {"double": 8 * rep.work_size, "float": 4 * rep.work_size}
    assert set(rep.builds) == {(t, p) for t in targets for p in PRECISIONS}
    for f in code.functions:
        assert rep.ops[f.name] == f.ops
    for f in ("control", "adaptive_law", "errors", "plant_rhs"):
        assert rep.ops[f] > 0
    for b in rep.builds.values():
        assert b.sections.text > 0 and b.sections.data == 0 and b.sections.bss == 0
        for f in rep.functions:
            fb = b.functions[f]
            assert 0 <= fb.frame <= fb.stack < 1024 and fb.stack_kind == "static", (b.target, b.precision, f)
            assert 0 < fb.code <= b.sections.text
        for f in ("control", "adaptive_law", "errors", "plant_rhs"):
            assert b.functions[f].stack > 0, (b.target, b.precision, f)
        assert sum(fb.code for fb in b.functions.values()) + b.static_code <= b.sections.text
    assert rep.dynamic_stack() == []
    text = format_report(rep)
    for f in rep.functions:
        assert f"{code.name}_{f}" in text
    assert f"{code.name.upper()}_WORK_SIZE = {rep.work_size} reals" in text
    for b in rep.builds.values():
        assert f"{b.target} {b.precision}" in text
        assert str(b.sections.text) in text
    return text


def test_report_host(controllers, sources, tmp_path):
    rep = build_report(controllers["chain2"], tmp_path, targets=("host",))
    _check_report(rep, sources[("chain2", "double")][1], ("host",))
    # an EmittedCode reports its own precision only
    code = sources[("chain2", "float")][1]
    rep_f = build_report(code, tmp_path / "f", targets=("host",))
    assert set(rep_f.builds) == {("host", "float")} and rep_f.work_bytes == {"float": 4 * rep.work_size}
    with pytest.raises(ValueError):
        build_report(code, tmp_path / "g", precisions=("double",))


def test_report_without_cross_toolchain(controllers, tmp_path, monkeypatch):
    """No arm-none-eabi-gcc: host rows only, and the report says what was skipped."""
    import fogen.checks.report as report

    real_which = shutil.which
    monkeypatch.setattr(report.shutil, "which",
                        lambda tool: None if tool.startswith("arm-none-eabi-") else real_which(tool))
    rep = build_report(controllers["chain2"], tmp_path)
    assert set(rep.builds) == {("host", "double"), ("host", "float")}
    assert len(rep.skipped) == 1 and "arm-none-eabi-gcc" in rep.skipped[0]
    assert "skipped cortex-m4" in format_report(rep)


@pytest.mark.target
def test_report_all_targets(controllers, sources, tmp_path):
    require_toolchain()
    rep = build_report(controllers["chain2"], tmp_path)
    text = _check_report(rep, sources[("chain2", "double")][1], ("host", "cortex-m4"))
    # float halves the work memory and, on the FPU, beats soft double in code size
    assert rep.build("cortex-m4", "float").sections.text < rep.build("cortex-m4", "double").sections.text
    assert not any(h.startswith("__aeabi_d") for h in rep.build("cortex-m4", "float").undefined)
    print("\n" + text)

"""Helpers shared by the test modules (one home: no test file imports another).

Specs built without YAML, paths of the bundled examples, subprocess and
thread-pool shorthands, the target-toolchain requirement, and the object
inspections behind the embedded-C memory rules.
"""

from __future__ import annotations

import builtins
import collections
import contextlib
import dataclasses
import io
import os
import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from fogen.checks.report import callgraph_info, find_cycle
from fogen.core.symbols import states
from fogen.frontend.spec import DesignSpec, IntegratorSpec, LeakageSpec, PlantSpec
from fogen.toolchain.compilers import COMPILERS as _REGISTRY
from fogen.toolchain.compilers import CROSS_CC
from support import qemu

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
C_SOURCES = Path(__file__).resolve().parent / "c"     # C programs the tests compile
JOBS = max(2, os.cpu_count() or 2)

#: the registry's compilers, keyed as the tests name them
R_ = sp.Rational
COMPILERS = {**{k: v for k, v in _REGISTRY.items() if k != CROSS_CC}, "arm-none-eabi-gcc": _REGISTRY[CROSS_CC]}


def c_source(file: str, **values: str) -> str:
    """A C test program from tests/support/c/: `@KEY@` placeholders replaced by values."""
    text = (C_SOURCES / file).read_text()
    for key, value in values.items():
        text = text.replace(f"@{key}@", str(value))
    left = re.search(r"@\w+@", text)
    if left:
        raise KeyError(f"{file}: placeholder left unfilled: {left.group(0)}")
    return text


def make_spec(phi, g=1, c=None, Gamma=None, lam=None, eta=1, a=1, name="plant",
              robust="sg", eps_min=0, alpha=sp.Rational(9, 10), chain_rule="paper") -> PlantSpec:
    """A PlantSpec from python values (phi: list of lists of sympy expressions)."""
    n = len(phi)
    q = [sum(len(f) for f in phi[:i + 1]) for i in range(n)]
    R = sp.Rational
    return PlantSpec(
        name=name, alpha=R(alpha), phi=tuple(tuple(sp.sympify(e) for e in f) for f in phi),
        g=sp.sympify(g),
        design=DesignSpec(
            c=tuple(R(v) for v in (c or [2] * n)),
            Gamma=tuple(sp.ImmutableMatrix(sp.eye(qi) * R(s)) for qi, s in zip(q, Gamma or [1] * n)),
            lam=tuple(R(v) for v in (lam or [1] * (n - 1))), eta=R(eta), a=R(a),
            eps_min=R(eps_min), robust=robust, chain_rule=chain_rule),
        integrator=IntegratorSpec(R(1, 100), R(100), R(1, 10**9)),
        spec_hash="0" * 64,
    )


def with_modifications(spec: PlantSpec, *, name: str | None = None, boundary_layer=None, D_max=None,
                       sigma_theta=0, sigma_rho=0, sigma_D=0, kind: str = "sigma",
                       dead_zone: bool = False, layer_rule: str = "fixed") -> PlantSpec:
    """The spec with deployable modifications (docs/method.md#deployable-modifications) set
    directly on its DesignSpec: boundary_layer a number (eps_inf; layer_rule "adaptive" makes the
    floor eps_inf D_bar/D_max), D_max, leakage, dead zone (of width eps)."""
    R = sp.Rational
    design = dataclasses.replace(
        spec.design,
        eps_min=R(boundary_layer) if boundary_layer is not None else spec.design.eps_min,
        boundary_layer=layer_rule if boundary_layer is not None else spec.design.boundary_layer,
        D_max=R(D_max) if D_max is not None else None,
        leakage=LeakageSpec(R(sigma_theta), R(sigma_rho), R(sigma_D), kind), dead_zone=dead_zone)
    return dataclasses.replace(spec, design=design, name=name or spec.name)


#: every modification at once (e-modification, so the laws of the lower steps carry |z_i|)
ALL_MODIFICATIONS = dict(boundary_layer=R_(1, 10), D_max=2, sigma_theta=R_(1, 100), sigma_rho=R_(1, 50),
                         sigma_D=R_(1, 200), kind="e", dead_zone=True)


def chain_spec(n: int, **kw) -> PlantSpec:
    """A strict-feedback chain of order n with scalar nonlinear regressors."""
    x = states(n)
    phi = [[sp.sin(x[i]) + x[i] ** 2 * x[0] / (1 + x[i] ** 2)] for i in range(n)]
    return make_spec(phi, name=f"chain{n}", **kw)


def graded_time_grid(T: float, h: float, graded: bool = True) -> np.ndarray:
    """Sample times like the fixed-memory integrator's CSV: 16 graded start-up substeps
    4 h (k/16)^3 in [0, 4 h), then the uniform nodes p h up to T (only those if not graded)."""
    tail = h * np.arange(4 if graded else 0, int(round(T / h)) + 1)
    if not graded:
        return tail
    return np.concatenate([4 * h * (np.arange(16) / 16) ** 3, tail])


def nonlinear_rhs(t, y):
    """A smooth 2-state test system for the implicit solvers (its Jacobian: nonlinear_jacobian)."""
    x1, x2 = y
    return np.array([x2 - 0.4 * x1 ** 2, -x1 - x2 + 0.5 * np.sin(t) - x2 ** 3])


def nonlinear_jacobian(t, y):
    x1, x2 = y
    return np.array([[-0.8 * x1, 1.0], [-1.0, -1.0 - 3.0 * x2 ** 2]])


def run(cmd, **kw) -> subprocess.CompletedProcess:
    """Run a command (arguments str()-ed), capturing text output, no stdin."""
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, stdin=subprocess.DEVNULL, **kw)


def parallel(fn, items):
    """map(fn, items) on a thread pool (compiler and QEMU runs are subprocesses)."""
    with ThreadPoolExecutor(JOBS) as pool:
        return list(pool.map(fn, items))


SKIP_REASON = "arm-none-eabi-gcc/qemu-system-arm not installed: run scripts/install-ci-deps.sh"


def require_toolchain() -> None:
    """Skip when the target toolchain (or host gcc) is missing; fail instead
    when FOGEN_REQUIRE_TARGET=1."""
    missing = qemu.missing_tools()
    if shutil.which(os.environ.get("CC") or "gcc") is None:
        missing.append(os.environ.get("CC") or "gcc")
    if not missing:
        return
    if os.environ.get("FOGEN_REQUIRE_TARGET") == "1":
        pytest.fail(f"{SKIP_REASON} (FOGEN_REQUIRE_TARGET=1; missing: {', '.join(missing)})")
    pytest.skip(SKIP_REASON)


# <math.h> of C99 (double names; float adds f, long double l)
MATH_FUNCTIONS = (
    "acos asin atan atan2 cos sin tan acosh asinh atanh cosh sinh tanh exp exp2 expm1 frexp "
    "ldexp ilogb log log10 log1p log2 logb modf scalbn scalbln cbrt fabs hypot pow sqrt erf "
    "erfc lgamma tgamma ceil floor nearbyint rint lrint llrint round lround llround trunc fmod "
    "remainder remquo copysign nan nextafter nexttoward fdim fmax fmin fma").split()

HEAP = {"malloc", "calloc", "realloc", "free", "alloca", "__alloca", "aligned_alloc",
        "posix_memalign", "memalign", "valloc", "pvalloc", "_malloc_r", "_calloc_r",
        "_realloc_r", "_free_r", "sbrk", "_sbrk", "brk"}
MUTABLE_TYPES = set("bBcCdDgGsSvV")   # nm: data, bss, common, small data, weak objects
# memcpy/memset: gcc lowers the integrator's array copies and clears to them even
# freestanding (it requires every C environment to provide them); no heap involved.
_ALLOWED_EXTERNAL = re.compile(
    r"^(?:(?:" + "|".join(MATH_FUNCTIONS) + r"|sincos)f?|__aeabi_\w+|__stack_chk_(?:fail|guard)"
    r"|memcpy|memset|memmove)$")


def nm_symbols(nm: str, obj: Path, *args: str) -> list[tuple[str, str]]:
    """[(type letter, name)] from nm."""
    p = run([nm, *args, obj])
    assert p.returncode == 0, p.stderr
    out = []
    for line in p.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2:
            out.append((parts[-2], parts[-1]))
    return out


def memory_violations(obj: Path, prefix: str, nm: str, functions: list[str]) -> list[str]:
    """Every breach of the memory rules in one object: heap or alloca references,
    external references beyond libm/libgcc, mutable statics, unprefixed symbols,
    missing or dynamic stack frames, recursion."""
    bad = []
    symbols = nm_symbols(nm, obj)
    undefined = {n for t, n in symbols if t == "U"}
    bad += [f"heap/alloca reference {n}" for n in sorted(undefined & HEAP)]
    bad += [f"external reference {n} (not libm/libgcc)" for n in sorted(undefined - HEAP)
            if not _ALLOWED_EXTERNAL.match(n)]
    bad += [f"mutable static {n} (nm type {t})" for t, n in symbols if t in MUTABLE_TYPES]
    for t, n in nm_symbols(nm, obj, "-g", "--defined-only"):
        if not n.startswith(prefix + "_"):
            bad.append(f"external symbol {n} lacks the prefix {prefix}_")
    su = obj.with_suffix(".su")
    frames = qemu.stack_usage(su)
    bad += [f"no stack usage for {f}" for f in functions if f not in frames]
    bad += [f"dynamic stack frame in {f}" for f in qemu.dynamic_stack_functions(su)]
    # recursion: a cycle in the compiler's call graph (calls into libm are leaves here)
    if cycle := find_cycle(callgraph_info(obj.with_suffix(".ci"))):
        bad.append("recursion " + " -> ".join(cycle))
    return bad


_BUILD_LINE = re.compile(r"^(\s*(?:\*|#) Build )([0-9a-f]{64})$", re.MULTILINE)
MANIFEST_HASH_FIELDS = ("build_hash", "file_sha256", "sha256")


def masked(name: str, text: str) -> str:
    """An emitted file with its build hash masked: the banner's `Build <hash>` line and, in the
    manifest, the fields that follow from it (build_hash, file_sha256, sha256)."""
    if name.endswith(".json"):
        import json

        data = json.loads(text)
        for key in MANIFEST_HASH_FIELDS:
            data[key] = "<masked>"
        return json.dumps(data, indent=2, sort_keys=True)
    return _BUILD_LINE.sub(r"\1<build hash>", text)


def banner_build_hashes(name: str, text: str) -> set[str]:
    """The build hashes a file states (banner lines; the manifest's build_hash)."""
    if name.endswith(".json"):
        import json

        return {json.loads(text)["build_hash"]}
    return set(m.group(2) for m in _BUILD_LINE.finditer(text))


@contextlib.contextmanager
def csv_opens(folder: Path):
    """Counts every open of a CSV file under folder, by file name: io.open is what open(),
    Path.open, Path.read_bytes and Path.read_text call."""
    counts: collections.Counter = collections.Counter()
    real = io.open

    def counting(file, *args, **kwargs):
        if isinstance(file, (str, bytes, os.PathLike)):
            path = Path(os.fsdecode(file))
            if path.suffix == ".csv" and folder in path.parents:
                counts[path.name] += 1
        return real(file, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(io, "open", counting)
        mp.setattr(builtins, "open", counting)
        yield counts

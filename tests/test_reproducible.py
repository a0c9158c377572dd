"""The emitted C does not depend on the machine that built it.

Each configuration below runs `fogen build` in a fresh process with an empty scheme
cache (so the kernel fit and every table are computed again) under a different BLAS
kernel (OPENBLAS_CORETYPE), BLAS thread count, numpy SIMD level
(NPY_DISABLE_CPU_FEATURES) and C-library ifunc selection (GLIBC_TUNABLES). The files
must be byte-identical to each other, and to the committed golden folder up to the build
hash (it hashes fogen's own source; tests/test_golden.py masks it the same way). Before the
design ran on fogen.fractional.detmath, Prescott and Haswell gave different mode tables.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from support.helpers import EXAMPLES, ROOT, masked

CONFIGS = {
    "prescott-1": {"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "1"},
    "sandybridge-2": {"OPENBLAS_CORETYPE": "Sandybridge", "OPENBLAS_NUM_THREADS": "2"},
    "haswell-2": {"OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_NUM_THREADS": "2"},
    "haswell-1-numpy-baseline": {"OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_NUM_THREADS": "1",
                                 "NPY_DISABLE_CPU_FEATURES": "X86_V3"},
    "glibc-no-fma": {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX"},
}
SPEC = "paper_second_order_sampled"


def _build(tmp_path, label: str, env_extra: dict[str, str]) -> dict[str, bytes]:
    cache = tmp_path / label / "cache"
    cache.mkdir(parents=True)
    cache.chmod(0o700)
    out = tmp_path / label / "out"
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("OPENBLAS_", "NPY_", "GLIBC_TUNABLES", "OMP_", "MKL_"))}
    env.update(env_extra, FOGEN_CACHE=str(cache))
    proc = subprocess.run([sys.executable, "-m", "fogen", "build", "-q", str(EXAMPLES / f"{SPEC}.yaml"),
                           "-o", str(out)], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{label}: {proc.stderr}"
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


@pytest.mark.slow
def test_emitted_code_is_byte_identical_across_blas_kernels_threads_and_simd(tmp_path):
    builds = {label: _build(tmp_path, label, env) for label, env in CONFIGS.items()}
    first_label, first = next(iter(builds.items()))
    for label, files in builds.items():
        assert sorted(files) == sorted(first), f"{label}: files differ"
        differing = [name for name in files if files[name] != first[name]]
        assert not differing, f"{label}: {differing} differ from the {first_label} build"
    golden = {p.name: p.read_text() for p in sorted((ROOT / "generated" / SPEC).iterdir())}
    assert sorted(golden) == sorted(first)
    stale = [name for name, data in first.items() if masked(name, data.decode()) != masked(name, golden[name])]
    assert not stale, f"{stale} differ from generated/{SPEC} beyond the build hash"

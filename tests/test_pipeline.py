"""The one pipeline (fogen.codegen.pipeline.Build): each stage once, the emitted-code cache
keyed by what the files depend on, and a warm simulation that neither derives nor emits."""

from __future__ import annotations

import numpy as np
import pytest

import fogen.codegen.emit as emit_module
import fogen.codegen.pipeline as pipeline
import fogen.design.derive as derive_module
from fogen.codegen.pipeline import Build, BuildOptions
from fogen.core.errors import FogenError
from fogen.frontend.spec import load_spec, simulation_overrides
from fogen.simulation.simulate import simulate
from support.helpers import ROOT

SPEC = ROOT / "examples" / "paper_second_order_sampled.yaml"


def _short(t_end: float = 0.5):
    return simulation_overrides(load_spec(SPEC), t_end=t_end)


def _forbid(monkeypatch, *what):
    def reached(*_a, **_k):
        raise AssertionError("a stage ran that the cache should have spared")
    for module, name in what:
        monkeypatch.setattr(module, name, reached)


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FOGEN_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_each_stage_runs_once_per_build(monkeypatch, private_cache):
    calls = {"derive": 0, "emit": 0}
    derive, emit = derive_module.derive, emit_module.emit

    def counted(name, fn):
        def run(*a, **k):
            calls[name] += 1
            return fn(*a, **k)
        return run
    monkeypatch.setattr(derive_module, "derive", counted("derive", derive))
    monkeypatch.setattr(emit_module, "emit", counted("emit", emit))
    b = Build(_short())
    assert b.derivation is b.derivation and b.code is b.code and b.emitted is b.emitted
    assert b.library() is b.library()
    assert calls == {"derive": 1, "emit": 1}
    assert b.emitted.files == b.code.files and b.manifest.build_hash == b.build_hash


def test_a_warm_simulation_neither_derives_nor_emits_and_gives_the_same_run(monkeypatch, private_cache):
    cold = simulate(Build(_short()), mode="sampled", progress=False, samples_only=True)
    _forbid(monkeypatch, (derive_module, "derive"), (emit_module, "emit"))
    warm_build = Build(_short())
    warm = simulate(warm_build, mode="sampled", progress=False, samples_only=True)
    assert "derivation" not in warm_build.__dict__ and "code" not in warm_build.__dict__
    assert np.array_equal(cold.data, warm.data) and cold.columns == warm.columns


def test_the_cache_entry_is_keyed_by_the_library_versions(monkeypatch, private_cache):
    first = Build(_short()).emitted
    versions = pipeline._library_versions()
    monkeypatch.setattr(pipeline, "_library_versions", lambda: {**versions, "casadi": "0.0.0-other"})
    assert pipeline._load(first.build_hash, first.name) is None        # another casadi: emitted again
    monkeypatch.setattr(pipeline, "_library_versions", lambda: versions)
    assert pipeline._load(first.build_hash, first.name).files == first.files


def test_a_corrupt_cache_entry_is_emitted_again(monkeypatch, private_cache):
    first = Build(_short()).emitted
    (entry,) = [p for p in private_cache.rglob("*") if p.is_file() and "emitted" in p.parts]
    entry.write_text(entry.read_text().replace("#include", "#inclued", 1))
    assert pipeline._load(first.build_hash, first.name) is None
    assert Build(_short()).emitted.files == first.files


def test_options_change_the_build_and_are_checked_when_made(private_cache):
    b = Build(_short())
    other = b.with_options(substeps=4)
    assert other.substeps == 4 and other.model is b.model and other.build_hash != b.build_hash
    assert other.manifest.substeps == 4 and b.manifest.substeps == b.substeps
    assert b.with_options(precision="float").manifest.precision == "float"
    for bad in (dict(precision="half"), dict(history="quad"), dict(substeps=0), dict(substeps=2.5),
                dict(substeps=True)):
        with pytest.raises(FogenError):
            BuildOptions(**bad)


def test_simulate_with_other_substeps_uses_that_build(private_cache):
    b = Build(_short(0.2))
    res = simulate(b, mode="sampled", substeps=4, progress=False)
    assert res.substeps == 4 and len(res.t) == 4 * round(0.2 / float(b.model.h)) + 1

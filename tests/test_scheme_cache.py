"""The user cache dir (fogen.core.cache) and the on-disk scheme cache
(fogen.fractional.scheme_cache): a cached scheme is bit-identical to a fresh
design, bad entries are recomputed, unsafe folders are refused, and
concurrent writers of one entry are safe."""

from __future__ import annotations

import json
import multiprocessing
import os
import stat
import sys
from pathlib import Path

import pytest

from fogen.core.cache import CacheDirError, cache_dir, cache_root
from fogen.core.files import write_atomic
from fogen.fractional import scheme_cache
from fogen.fractional.fixed_memory import design_scheme, design_scheme_fresh
from fogen.fractional.scheme_cache import (cached_scheme, entry_key, entry_path, load_entry,
                                           scheme_from_plain, scheme_to_plain)
from support import cache_workers
from support.helpers import EXAMPLES, run

ARGS = cache_workers.ARGS


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv("FOGEN_CACHE", str(root))
    return root


def bits(value):
    """Every float as float.hex (so -0.0 != 0.0 and any last-bit change shows)."""
    if isinstance(value, dict):
        return {k: bits(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [bits(v) for v in value]
    if isinstance(value, float):
        return value.hex()
    return value


def no_design(*_args):
    raise AssertionError("designed although the entry is cached")


# -- the cache directory -------------------------------------------------------

def test_cache_root_rule(tmp_path, monkeypatch):
    monkeypatch.setenv("FOGEN_CACHE", str(tmp_path / "a"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert cache_root() == tmp_path / "a"
    monkeypatch.delenv("FOGEN_CACHE")
    assert cache_root() == tmp_path / "x" / "fogen"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_root() == tmp_path / "home" / ".cache" / "fogen"


def test_cache_dir_created_private(tmp_path, monkeypatch):
    monkeypatch.setenv("FOGEN_CACHE", str(tmp_path / "deep" / "cache"))
    old = os.umask(0o022)
    try:
        sub = cache_dir("schemes")
    finally:
        os.umask(old)
    for folder in (tmp_path / "deep", sub.parent, sub):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert sub == tmp_path / "deep" / "cache" / "schemes"


def test_cache_dir_refuses_group_writable(tmp_path, monkeypatch):
    root = tmp_path / "shared"
    root.mkdir()
    root.chmod(0o770)
    monkeypatch.setenv("FOGEN_CACHE", str(root))
    with pytest.raises(CacheDirError, match="writable by group or others"):
        cache_dir("schemes")
    assert not (root / "schemes").exists()


def test_cache_dir_refuses_foreign_owner(tmp_path, monkeypatch):
    monkeypatch.setenv("FOGEN_CACHE", str(tmp_path / "c"))
    cache_dir()
    uid = os.getuid()
    monkeypatch.setattr(os, "getuid", lambda: uid + 1)      # the folder now belongs to someone else
    with pytest.raises(CacheDirError, match="owned by uid"):
        cache_dir("schemes")


def test_cache_dir_refuses_a_file(tmp_path, monkeypatch):
    (tmp_path / "f").write_text("")
    monkeypatch.setenv("FOGEN_CACHE", str(tmp_path / "f"))
    with pytest.raises(CacheDirError):
        cache_dir()


def test_refusal_is_one_line_exit_2(tmp_path):
    root = tmp_path / "shared"
    root.mkdir()
    root.chmod(0o777)
    env = {**os.environ, "FOGEN_CACHE": str(root)}
    proc = run([sys.executable, "-m", "fogen.cli", "build", EXAMPLES / "paper_second_order.yaml",
                "-o", tmp_path / "out", "--force"], env=env)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("fogen: error:")]
    assert len(errors) == 1 and "writable by group or others" in errors[0] and str(root) in errors[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_write_atomic_leaves_no_temporary(tmp_path):
    target = tmp_path / "entry.json"
    write_atomic(target, b"one")
    write_atomic(target, b"two")
    assert target.read_bytes() == b"two"
    assert [p.name for p in tmp_path.iterdir()] == ["entry.json"]


# -- the scheme cache ------------------------------------------------------------

@pytest.mark.parametrize("args", [ARGS, (0.98, 0.01, 30.0, 1e-9, True, 4, 10.0),
                                  (0.5, 0.02, 5.0, 1e-8, False, 6, 3.0)])
def test_cached_scheme_is_bit_identical(cache, monkeypatch, args):
    fresh = design_scheme_fresh(*args)
    first = cached_scheme(*args)                       # designs and stores
    path = entry_path(entry_key(*args))
    assert path.is_file()
    monkeypatch.setattr(scheme_cache, "design_scheme_fresh", no_design)
    second = cached_scheme(*args)                      # from disk
    assert second == fresh == first
    assert bits(scheme_to_plain(second)) == bits(scheme_to_plain(fresh))
    assert type(second.graded) is type(fresh.graded) and type(second.lam) is tuple


def test_design_scheme_goes_through_the_cache(cache, monkeypatch):
    design_scheme.cache_clear()
    design_scheme(*ARGS)
    assert len(list((cache / "schemes").glob("*.json"))) == 1
    design_scheme.cache_clear()
    monkeypatch.setattr(scheme_cache, "design_scheme_fresh", no_design)
    assert design_scheme(*ARGS) == design_scheme_fresh(*ARGS)
    design_scheme.cache_clear()


def test_key_covers_every_argument_and_the_source(cache):
    base = entry_key(*ARGS)
    for i in range(len(ARGS)):
        changed = list(ARGS)
        changed[i] = (not ARGS[i]) if isinstance(ARGS[i], bool) else ARGS[i] * 2
        assert entry_path(entry_key(*changed)) != entry_path(base)
    assert {"fogen", "source", "format"} <= set(base)
    assert len(base["source"]) == 64


@pytest.mark.parametrize("damage", ["truncate", "garbage", "other_key", "tampered", "not_a_file"])
def test_bad_entry_is_recomputed(cache, damage):
    fresh = design_scheme_fresh(*ARGS)
    cached_scheme(*ARGS)
    key = entry_key(*ARGS)
    path = entry_path(key)
    text = path.read_text()
    if damage == "truncate":
        path.write_text(text[: len(text) // 2])
    elif damage == "garbage":
        path.write_bytes(b"\xff\x00 not json")
    elif damage == "other_key":
        entry = json.loads(text)
        entry["key"]["alpha"] = (0.71).hex()
        path.write_text(json.dumps(entry))
    elif damage == "tampered":
        entry = json.loads(text)
        entry["payload"]["lam"][0] *= 1.0000001
        path.write_text(json.dumps(entry))
    else:
        path.unlink()
        path.mkdir()
    assert load_entry(path, key) is None
    if damage == "not_a_file":
        path.rmdir()
    assert cached_scheme(*ARGS) == fresh
    assert load_entry(path, key) == fresh              # rewritten


def test_classical_alpha_is_not_cached(cache):
    s = cached_scheme(1.0, 0.01, 10.0, 1e-9, True, 4, 10.0)
    assert s.classical
    assert not (cache / "schemes").exists() or not list((cache / "schemes").iterdir())


def test_invalid_arguments_raise_and_store_nothing(cache):
    with pytest.raises(ValueError):
        cached_scheme(0.7, -0.01, 1.0, 1e-6, True, 4, 10.0)
    assert not list((cache / "schemes").glob("*.json"))


def test_plain_round_trip():
    fresh = design_scheme_fresh(*ARGS)
    again = scheme_from_plain(json.loads(json.dumps(scheme_to_plain(fresh))))
    assert again == fresh and bits(scheme_to_plain(again)) == bits(scheme_to_plain(fresh))


# -- concurrency -------------------------------------------------------------------

def _spawn(target, workers: int, *extra):
    ctx = multiprocessing.get_context("spawn")
    barrier = ctx.Barrier(workers)
    queue = ctx.Queue()
    procs = [ctx.Process(target=target, args=(barrier, queue, *extra)) for _ in range(workers)]
    for p in procs:
        p.start()
    results = [json.loads(queue.get(timeout=300)) for _ in procs]
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    return results


def test_concurrent_first_designs(cache):
    results = _spawn(cache_workers.design_at_once, 3)
    fresh = bits(scheme_to_plain(design_scheme_fresh(*ARGS)))
    assert all(bits(r) == fresh for r in results)
    names = [p.name for p in (cache / "schemes").iterdir()]
    assert names == [entry_path(entry_key(*ARGS)).name]          # one entry, no temporary left


def test_concurrent_writers_of_one_entry(cache):
    results = _spawn(cache_workers.write_and_read, 3, 40)
    fresh = bits(scheme_to_plain(design_scheme_fresh(*ARGS)))
    assert [r["bad"] for r in results] == [0, 0, 0]             # every read saw a whole, valid entry
    assert all(bits(r["scheme"]) == fresh for r in results)
    assert len(list((cache / "schemes").iterdir())) == 1
    assert load_entry(entry_path(entry_key(*ARGS)), entry_key(*ARGS)) == design_scheme_fresh(*ARGS)

"""The compile cache (issue 8 item 5): private, verified before every load.

Loading a shared library runs its constructors, so a library someone else could
have put in the cache is code execution. The cache folder must be the user's
and not writable by others; each entry's library must match the sha256 recorded
when fogen built it. A planted library is never loaded.
"""

from __future__ import annotations

import os
import stat
import subprocess
from pathlib import Path

import pytest

from fogen.toolchain import cbuild
from support.helpers import c_source
from fogen.toolchain.cbuild import DIGEST, LIBRARY, UnsafeCache, cache_dir, compile_shared, load

SOURCE = {"probe.c": "double probe_twice(double x);\ndouble probe_twice(double x) { return 2.0 * x; }\n"}
@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    path = tmp_path / "cache"
    monkeypatch.setenv("FOGEN_CACHE", str(path))
    return path


def _planted_library(tmp_path: Path, marker: Path) -> Path:
    src = tmp_path / "planted.c"
    src.write_text(c_source("cache_plant.c").replace("MARKER", f'"{marker}"'))
    lib = tmp_path / "planted.so"
    subprocess.run([cbuild.find_cc(), "-shared", "-fPIC", str(src), "-o", str(lib)], check=True)
    return lib


def test_cache_is_created_private(cache):
    assert cache_dir() == cache
    assert stat.S_IMODE(os.stat(cache).st_mode) == 0o700


def test_default_location_honours_xdg_cache_home(tmp_path, monkeypatch):
    monkeypatch.delenv("FOGEN_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "fogen"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "fogen"


def test_a_cache_writable_by_others_is_refused(cache):
    cache.mkdir(mode=0o700)
    os.chmod(cache, 0o777)
    with pytest.raises(UnsafeCache, match="writable by group or others") as info:
        cache_dir()
    assert "\n" not in str(info.value) and "FOGEN_CACHE" in str(info.value)


def test_a_cache_owned_by_someone_else_is_refused(cache):
    if os.getuid() != 0:
        pytest.skip("only root can give a folder to another user")
    cache.mkdir(mode=0o700)
    os.chown(cache, 65534, 65534)
    with pytest.raises(UnsafeCache, match="owned by uid 65534"):
        cache_dir()


def test_a_symlinked_cache_is_refused(cache, tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir(mode=0o700)
    cache.symlink_to(target)
    with pytest.raises(UnsafeCache, match="symbolic link"):
        cache_dir()


def test_entries_carry_their_digest_and_load(cache):
    lib = compile_shared(SOURCE, "probe.c")
    assert lib.parent.parent == cache and (lib.parent / DIGEST).exists()
    assert stat.S_IMODE(os.stat(lib.parent).st_mode) & 0o022 == 0
    f = load(lib).probe_twice
    import ctypes

    f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double]
    assert f(2.0) == 4.0
    assert compile_shared(SOURCE, "probe.c") == lib           # cached


def test_a_swapped_library_is_never_loaded(cache, tmp_path):
    """The attack of the issue: replace lib.so in an entry. Its digest no longer
    matches: compile_shared rebuilds the entry and the planted constructor never runs."""
    lib = compile_shared(SOURCE, "probe.c")
    marker = tmp_path / "constructor-ran"
    os.replace(_planted_library(tmp_path, marker), lib)
    with pytest.raises(UnsafeCache):
        load(lib)                                              # load alone refuses it
    rebuilt = compile_shared(SOURCE, "probe.c")
    load(rebuilt)
    assert not marker.exists()


def test_a_planted_entry_with_a_forged_digest_in_an_open_cache_is_refused(cache, tmp_path):
    """With a digest that matches, the folder permissions are what protects: an entry
    (or cache) writable by others is not trusted."""
    lib = compile_shared(SOURCE, "probe.c")
    marker = tmp_path / "constructor-ran"
    os.replace(_planted_library(tmp_path, marker), lib)
    (lib.parent / DIGEST).write_text(cbuild._sha256(lib) + "\n")
    os.chmod(lib.parent, 0o777)
    with pytest.raises(UnsafeCache):
        load(lib)
    assert not marker.exists()


def test_load_refuses_libraries_outside_the_cache(cache, tmp_path):
    marker = tmp_path / "constructor-ran"
    planted = _planted_library(tmp_path, marker)
    with pytest.raises(UnsafeCache, match="not a verified compile cache entry"):
        load(planted)
    renamed = planted.with_name(LIBRARY)
    os.replace(planted, renamed)
    with pytest.raises(UnsafeCache):
        load(renamed)
    assert not marker.exists()


def test_the_cli_reports_an_unsafe_cache_in_one_line(cache, capsys):
    from support.helpers import EXAMPLES

    from fogen.cli import main

    cache.mkdir(mode=0o700)
    os.chmod(cache, 0o777)
    code = main(["verify", str(EXAMPLES / "paper_second_order.yaml"), "--points", "1", "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "refusing to use the" in err[0] and "FOGEN_CACHE" in err[0]


def test_a_long_source_is_built_at_the_lower_host_optimisation(cache, monkeypatch):
    """compile_shared takes fogen.toolchain.compilers.host_opt of the source: HOST_OPT, and
    HOST_OPT_LARGE beyond LARGE_SOURCE characters."""
    from fogen.toolchain.compilers import HOST_OPT, HOST_OPT_LARGE, LARGE_SOURCE
    commands = []
    real_run = cbuild.subprocess.run

    def spy(cmd, **kw):
        commands.append(cmd)
        return real_run(cmd, **kw)

    monkeypatch.setattr(cbuild.subprocess, "run", spy)
    long_source = {"probe.c": SOURCE["probe.c"] + "/*" + " " * LARGE_SOURCE + "*/\n"}
    assert load(compile_shared(long_source, "probe.c")).probe_twice is not None
    compile_shared(SOURCE, "probe.c")
    assert [HOST_OPT_LARGE in c for c in commands] == [True, False]
    assert [HOST_OPT in c for c in commands] == [False, True]

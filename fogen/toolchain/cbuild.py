"""Compile emitted C on the host and load it with ctypes.

Used by `fogen verify`, `fogen simulate` and the tests. The flags are the
strict set the emitted code promises to pass without warnings, at the
optimisation level of fogen.toolchain.compilers.host_opt.

The compile cache is private: $FOGEN_CACHE, else $XDG_CACHE_HOME/fogen, else
~/.cache/fogen, created 0700; a cache folder (or entry) not owned by the user
or writable by others is refused, since loading a library runs its code. An
entry is keyed by the sha256 of everything that shapes the library (sources,
compiler, flags) and holds lib.so with its own sha256 beside it (lib.so.sha256),
both written into a private temporary folder and renamed into place at once;
the digest is checked before every load.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

from fogen.core.cache import CacheDirError, require_private
from fogen.core.cache import cache_dir as _cache_dir
from fogen.core.errors import InternalError, echo

from fogen.toolchain.compilers import STRICT_FLAGS, host_opt, host_cc as find_cc  # noqa: F401  (re-exported)

LIBRARY = "lib.so"
DIGEST = LIBRARY + ".sha256"


#: The compile cache could be written by someone else: refuse to load from it.
UnsafeCache = CacheDirError


def cache_dir() -> Path:
    """The private compile cache: the user cache root of fogen.core.cache (created 0700,
    refused when unsafe); entries are sub-folders named by their content hash."""
    return _cache_dir(what="the compile cache")


def _require_private(path: Path, what: str) -> None:
    require_private(path, what)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _entry_valid(entry: Path) -> bool:
    """entry holds a library whose digest matches the recorded one (and is private)."""
    try:
        _require_private(entry, "the compile cache entry")
        recorded = (entry / DIGEST).read_text().strip()
        lib = entry / LIBRARY
        st = os.lstat(lib)
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o022:
            return False
        return _sha256(lib) == recorded
    except (OSError, UnsafeCache):
        return False


def compile_shared(files: dict[str, str], main_source: str, opt: str | None = None) -> Path:
    """Compile `main_source` (a key of files) to a shared library, cached by content;
    `opt` defaults to fogen.toolchain.compilers.host_opt of the source.
    Returns the path of the library (its digest verified)."""
    cc = find_cc()
    opt = opt or host_opt(files[main_source])
    cmd = [cc, *STRICT_FLAGS, opt, "-fPIC", "-shared", main_source, "-o", LIBRARY, "-lm"]

    def build(tmp: Path) -> None:
        for name, text in files.items():
            (tmp / name).write_text(text)
        proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if proc.returncode != 0:
            first = next((line for line in proc.stderr.splitlines() if "error" in line), proc.stderr.strip())
            raise InternalError(f"the emitted C does not compile ({' '.join(cmd[:1] + cmd[-5:])}): "
                                f"{echo(first, 300)}", detail=proc.stderr)

    return cached_library(repr((sorted(files.items()), main_source, cmd)), build)


def cached_library(key_material: str, build) -> Path:
    """The library `build(folder)` writes as folder/lib.so, cached under the sha256 of
    `key_material` (everything that shapes it: sources, compiler, flags). `build` runs in a
    private temporary folder of the cache only on a miss. Returns the path of the library
    (its digest verified)."""
    key = hashlib.sha256(key_material.encode()).hexdigest()[:32]
    cache = cache_dir()
    entry = cache / key
    if _entry_valid(entry):
        return entry / LIBRARY
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=cache))      # 0700
    try:
        build(tmp)
        (tmp / DIGEST).write_text(_sha256(tmp / LIBRARY) + "\n")
        if _entry_valid(entry):                           # another process finished it meanwhile
            return entry / LIBRARY
        if entry.exists() or entry.is_symlink():          # a stale or damaged entry: replace it
            _remove(entry)
        try:
            os.replace(tmp, entry)
        except OSError:          # another process won the race: use theirs if it is sound
            if not _entry_valid(entry):
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    if not _entry_valid(entry):
        raise InternalError(f"compile cache entry {echo(entry, 120)} failed its digest check after writing")
    return entry / LIBRARY


def _remove(path: Path) -> None:
    if path.is_symlink() or not path.is_dir():
        path.unlink()
    else:
        shutil.rmtree(path)


def load(lib: Path) -> ctypes.CDLL:
    """Load a library compile_shared returned, after checking its folder is private
    and its digest matches the one recorded when it was built."""
    lib = Path(lib)
    if lib.name != LIBRARY or not _entry_valid(lib.parent):
        raise UnsafeCache(f"refusing to load {echo(lib, 120)}: not a verified compile cache entry "
                          "(its digest or permissions do not match)")
    return ctypes.CDLL(str(lib))

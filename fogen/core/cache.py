"""The user's fogen cache directory: one rule for everything that caches.

    $FOGEN_CACHE                   if set
    $XDG_CACHE_HOME/fogen          else, if XDG_CACHE_HOME is set (and absolute)
    ~/.cache/fogen                 else

`cache_dir("schemes")` is a subfolder of it. Every folder fogen creates there
is mode 0700; an existing one is used only if it is a directory owned by the
current user and not writable by group or others (a cache whose entries
someone else can plant is refused: CacheDirError, exit 2, one line).
Writers use `fogen.core.files.write_atomic` (a temporary name in the same
folder, then os.replace), so a reader never sees half an entry and concurrent
writers of the same entry are safe.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from fogen.core.errors import FogenError, echo


class CacheDirError(FogenError):
    """The cache directory cannot be used safely."""


def cache_root() -> Path:
    """The cache root by the rule above (not created)."""
    env = os.environ.get("FOGEN_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and Path(xdg).is_absolute():      # the XDG spec: relative values are ignored
        return Path(xdg) / "fogen"
    return Path.home() / ".cache" / "fogen"


def _check(path: Path, what: str = "the cache directory") -> None:
    """path is a directory (not a symlink) owned by this user and writable by nobody else."""
    try:
        st = os.lstat(path)
    except OSError as exc:
        raise CacheDirError(f"{what} {echo(path, 120)}: {exc.strerror or exc}") from None
    problem = None
    if stat.S_ISLNK(st.st_mode):
        problem = "is a symbolic link"
    elif not stat.S_ISDIR(st.st_mode):
        problem = "is not a directory"
    elif hasattr(os, "getuid") and st.st_uid != os.getuid():
        problem = f"is owned by uid {st.st_uid}, not by you (uid {os.getuid()})"
    elif st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        problem = f"is writable by group or others (mode {stat.S_IMODE(st.st_mode):04o})"
    if problem:
        raise CacheDirError(f"refusing to use {what} {echo(path, 120)}: it {problem}; remove it or set "
                            "FOGEN_CACHE to a private directory (code or data planted there would be loaded)")


def _make(path: Path) -> None:
    """mkdir -p with mode 0700 for every folder created here."""
    if path.is_dir():
        return
    if not path.parent.is_dir() and path.parent != path:
        _make(path.parent)
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass                                # created concurrently: checked by the caller
    except OSError as exc:
        raise CacheDirError(f"cannot create cache directory {path}: {exc.strerror}") from None


def cache_dir(*parts: str, what: str = "the cache directory") -> Path:
    """The cache root (or its subfolder `parts`), created 0700 and checked."""
    root = cache_root()
    _make(root)
    _check(root, what)
    path = root.joinpath(*parts)
    if path != root:
        _make(path)
        _check(path, what)
    return path


def require_private(path: Path, what: str) -> None:
    """Refuse (CacheDirError) a cache folder or entry someone else could have written."""
    _check(path, what)

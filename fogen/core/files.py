"""The files fogen writes for the user, and the folders it writes them into.

Every file fogen writes outside a build folder (simulate's CSV, its sidecar and
plots; a sweep's parts, results, summary and plots; tune's best.yaml, trials.csv
and plots; the study's pages and figures; cache entries; an example copied out)
goes through `replace_atomically`: the bytes go into a new file beside the target
(created with O_EXCL | O_NOFOLLOW, so nothing that was there is opened), are
flushed and fsynced, and the file is then renamed onto the target (os.replace).
A reader sees the old file or the new one, never half of one; a write that fails
(a full disk) leaves the old file as it was and removes the temporary one; a
symlink planted at the target is replaced, its target never opened.
`replace_together` does the same for files that describe each other (a CSV and
its sidecar): all are written before the first is renamed. The build folder has
its own all-or-none writer (fogen/codegen/output.py).

`check_output_dir` checks an output folder (-o) before any work.
"""

from __future__ import annotations

import errno
import io
import os
import secrets
import stat
import tempfile
from pathlib import Path
from typing import IO, Any, Callable, Sequence

from fogen.core.errors import FogenError, echo

Writer = Callable[[IO[Any]], None]
_NAME_KEPT = 80                    # of the target's name in the temporary name (NAME_MAX is 255)


def _temporary(path: Path, mode: int, text: bool) -> tuple[Path, IO[Any]]:
    """A new file beside `path`, open for writing (permissions: mode & ~umask)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = path.parent / f".{path.name[:_NAME_KEPT]}.{secrets.token_hex(6)}.tmp"
        try:
            fd = os.open(tmp, flags, mode)
        except FileExistsError:
            continue
        fh = os.fdopen(fd, "wb")
        return tmp, (io.TextIOWrapper(fh, encoding="utf-8", newline="") if text else fh)
    raise FileExistsError(f"no free temporary name beside {path}")


def replace_together(files: Sequence[tuple[str | os.PathLike[str], Writer]], *, text: bool = False,
                     mode: int = 0o666) -> None:
    """For each (path, write): write(fh) into a temporary file beside path (fh: binary, or
    text (UTF-8, newline="") with text=True); when every one is written and synced, rename
    each onto its path in order. On any failure before the renames every temporary file is
    removed and no target has changed. OSError propagates."""
    done: list[tuple[Path, Path]] = []
    try:
        for target, write in files:
            target = Path(target)
            if target.is_dir() and not target.is_symlink():
                raise IsADirectoryError(21, "Is a directory", os.fspath(target))
            tmp, fh = _temporary(target, mode, text)
            done.append((tmp, target))
            with fh:
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
        for tmp, target in done:
            os.replace(tmp, target)
    except BaseException:
        for tmp, _ in done:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        raise


def replace_atomically(path: str | os.PathLike[str], write: Writer, *, text: bool = False,
                       mode: int = 0o666) -> None:
    """write(fh) to a temporary file beside `path`, then os.replace onto it (see the module
    docstring): the file is whole or as it was."""
    replace_together([(path, write)], text=text, mode=mode)


def write_atomic(path: str | os.PathLike[str], data: bytes | str, *, mode: int = 0o666) -> None:
    """`data` (str: UTF-8) as the whole content of `path`, atomically."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    replace_atomically(path, lambda fh: fh.write(raw), mode=mode)


def save_figure(fig, path: str | os.PathLike[str], **savefig: Any) -> Path:
    """fig.savefig to `path`, atomically (the format from the suffix unless given)."""
    path = Path(path)
    savefig.setdefault("format", path.suffix.lstrip(".") or "png")
    replace_atomically(path, lambda fh: fig.savefig(fh, **savefig))
    return path


def create_new(path: str | os.PathLike[str], data: bytes | str) -> None:
    """`data` as a new file at `path`, which must not exist (FileExistsError; not even as a
    dangling symlink): written beside it, then hard-linked into place (link refuses an
    existing name, so two racing writers cannot both succeed), whole or absent. Where the
    file system has no hard links the name is checked, then the file renamed there."""
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    tmp, fh = _temporary(path, 0o666, False)
    try:
        with fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        try:
            os.link(tmp, path, follow_symlinks=False)
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
                raise
            if os.path.lexists(path):
                raise FileExistsError(errno.EEXIST, "File exists", os.fspath(path)) from None
            os.replace(tmp, path)
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def check_output_dir(path: str | os.PathLike[str], option: str = "-o") -> Path:
    """The output folder, checked before any work: an existing directory, or one
    that can be created (its nearest existing ancestor is a directory in which a
    folder can be made: probed by making and removing one). FogenError otherwise."""
    out = Path(path)
    shown = echo(os.fspath(out), 120)
    if "\0" in os.fspath(out):
        raise FogenError(f"{option} {shown}: a path cannot contain a NUL character")
    probe = out
    while True:
        try:
            st = os.stat(probe)
            break
        except (FileNotFoundError, NotADirectoryError):
            if probe.parent == probe:
                raise FogenError(f"{option} {shown}: no existing folder on this path") from None
            probe = probe.parent
        except OSError as exc:
            raise FogenError(f"{option} {shown}: {echo(probe, 120)}: {exc.strerror or exc}") from None
    if not stat.S_ISDIR(st.st_mode):
        what = "is" if probe == out else "is on the path and"
        raise FogenError(f"{option} {shown}: {echo(probe, 120)} {what} not a directory")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".fogen-probe-", dir=probe))
    except OSError as exc:
        raise FogenError(f"{option} {shown}: cannot create folders in {echo(probe, 120)}: "
                         f"{exc.strerror or exc}") from None
    return out


def make_output_dir(path: str | os.PathLike[str], option: str = "-o") -> Path:
    """check_output_dir, then create the folder (mkdir -p; FogenError when that fails)."""
    out = check_output_dir(path, option)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FogenError(f"{option} {echo(os.fspath(out), 120)}: cannot create it: {exc.strerror or exc}") from None
    return out

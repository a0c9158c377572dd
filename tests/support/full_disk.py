"""A full disk for fogen.core.files: the k-th temporary file opened from now on fails with
ENOSPC after its first bytes, as a write onto a full file system does."""

from __future__ import annotations

import errno

import fogen.core.files as files

KEPT = 16          # bytes that reach the file before the disk is full


class _FullFile:
    """A file object whose writes fail once KEPT bytes are written."""

    def __init__(self, fh):
        self._fh = fh
        self._room = KEPT

    def write(self, data):
        if len(data) > self._room:
            self._fh.write(data[: self._room])
            self._room = 0
            raise OSError(errno.ENOSPC, "No space left on device")
        self._room -= len(data)
        return self._fh.write(data)

    def __getattr__(self, name):
        return getattr(self._fh, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._fh.close()
        return False


def fill_disk(monkeypatch, on: int = 1) -> list[str]:
    """From now on the `on`-th temporary file (1-based) hits a full disk; returns the list of
    temporary paths opened (to check that none is left)."""
    real = files._temporary
    opened: list[str] = []

    def temporary(path, mode, text):
        tmp, fh = real(path, mode, text)
        opened.append(str(tmp))
        return tmp, (_FullFile(fh) if len(opened) == on else fh)

    monkeypatch.setattr(files, "_temporary", temporary)
    return opened

"""Errors a user sees. Every user-facing failure is a FogenError: the CLI
prints its one-line message and exits with status 2, never a traceback."""

from __future__ import annotations


class FogenError(Exception):
    """A problem the user can fix (bad spec, bad option, failed check)."""

    exit_code = 2


class SpecError(FogenError):
    """A problem in a spec file, located by file, key and YAML line."""

    def __init__(self, file: str, key: str, message: str, line: int | None = None):
        self.file = file
        self.key = key
        self.line = line
        self.message = message
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line is not None else self.file
        key = f" {self.key}:" if self.key else ""
        return f"{where}:{key} {self.message}"

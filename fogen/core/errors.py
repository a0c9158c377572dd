"""Errors a user sees. Every user-facing failure is a FogenError: the CLI
prints its one-line message and exits with its exit code (2: bad input),
never a traceback. `echo` is the one way a message quotes user text.

Exit codes of the command line (README, `fogen --help`):
    0 ok, 1 verification failed, 2 bad input, 3 simulation diverged (or its controller step
    refused samples: an ERR_* status), 4 internal error.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_VERIFY_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_INTERNAL = 4

ECHO_LIMIT = 40              # characters of user text quoted in a message
MESSAGE_LIMIT = 600          # characters of a whole message line

_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def echo(text: object, limit: int = ECHO_LIMIT) -> str:
    """User text as a message may quote it: on one line, control and other
    non-printable characters escaped (\\n, \\x1b, \\u202e), cut to `limit`
    characters with '...' (the count is of the escaped text)."""
    out = []
    size = 0
    for ch in str(text):
        piece = ch if ch.isprintable() else _ESCAPES.get(ch) or (
            f"\\x{ord(ch):02x}" if ord(ch) < 0x100 else f"\\u{ord(ch):04x}" if ord(ch) < 0x10000
            else f"\\U{ord(ch):08x}")
        out.append(piece)
        size += len(piece)
        if size > limit:
            break
    escaped = "".join(out)
    return escaped if len(escaped) <= limit else escaped[: max(limit - 3, 0)] + "..."


def one_line(message: object, limit: int = MESSAGE_LIMIT) -> str:
    """A whole message on one line: runs of whitespace collapsed, everything
    else as `echo` shows it, at most `limit` characters."""
    return echo(" ".join(str(message).split()), limit)


class FogenError(Exception):
    """A problem the user can fix (bad spec, bad option, failed check)."""

    exit_code = EXIT_BAD_INPUT


class InternalError(FogenError):
    """fogen itself failed (e.g. the emitted C does not compile): exit status 4.
    `detail` (e.g. the compiler's output) is shown with --debug."""

    exit_code = EXIT_INTERNAL

    def __init__(self, message: str, detail: str = ""):
        super().__init__(message)
        self.detail = detail


class SpecError(FogenError):
    """A problem in a spec file, located by file, key and YAML line."""

    def __init__(self, file: str, key: str, message: str, line: int | None = None):
        self.file = file
        self.key = key
        self.line = line
        self.message = message
        super().__init__(str(self))

    def __str__(self) -> str:
        file = echo(self.file, 200)
        where = f"{file}:{self.line}" if self.line is not None else file
        key = f" {echo(self.key, 80)}:" if self.key else ""
        return f"{where}:{key} {one_line(self.message)}"

"""A progress line with ETA on stderr (only when stderr is a terminal) and a final
summary line (always)."""

from __future__ import annotations

import sys
import time


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """update(done, counts) redraws at most 10 times a second; close(line) ends with `line`."""

    def __init__(self, total: int, label: str, stream=None, enabled: bool | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total, self.label = total, label
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._shown = False

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def update(self, done: int, note: str = "") -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < 0.1 and done < self.total:
            return
        self._last = now
        frac = done / self.total if self.total else 1.0
        elapsed = now - self.t0
        eta = _clock(elapsed / done * (self.total - done)) if done else "--:--"
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label} [{bar:<30}] {done}/{self.total} {100 * frac:5.1f}% "
                          f"elapsed {_clock(elapsed)} ETA {eta} {note}\x1b[K")
        self.stream.flush()
        self._shown = True

    def close(self, line: str) -> None:
        if self._shown:
            self.stream.write("\r\x1b[K")
        self.stream.write(line + "\n")
        self.stream.flush()

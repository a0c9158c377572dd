"""What a check of `fogen verify` returns: one CheckResult per check (comparisons, worst
relative error, tolerance), SampledCheck for a verdict without an error (ok, WARN, FAIL,
skip), and the VerifyReport of a run. Every check has a `verdict`, one of VERDICTS:
ok and skip pass, warn passes unless verify runs --strict, fail fails."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

VERDICTS = ("ok", "warn", "fail", "skip")


def _number(value: float) -> float | None:
    """A figure as JSON has it: a finite float, else None (null; never the string "nan")."""
    return float(value) if math.isfinite(value) else None


@dataclass(frozen=True)
class CheckResult:
    name: str
    count: int          # scalar comparisons made
    worst: float        # worst relative error seen
    tol: float
    where: str          # what the worst case was
    note: str = ""      # extra figure worth printing
    applicable: bool = True   # False: the design has nothing of this kind (n = 1: no partials)

    @property
    def passed(self) -> bool:
        """At least one comparison, all within tolerance (0 comparisons never pass)."""
        return self.applicable and self.count > 0 and bool(np.isfinite(self.worst)) and self.worst <= self.tol

    @property
    def verdict(self) -> str:
        """skip (nothing of this kind to compare), ok or fail."""
        return "skip" if not self.applicable else "ok" if self.passed else "fail"

    def summary(self) -> dict:
        """The check as `verify --json` reports it: status (the verdict), numbers or null."""
        return dict(name=self.name, status=self.verdict, applicable=self.applicable, passed=self.passed,
                    comparisons=self.count, worst=_number(self.worst), tolerance=_number(self.tol),
                    where=self.where, note=self.note)

    def line(self) -> str:
        if not self.applicable:
            return f"n/a  {self.name}: nothing to compare" + (f" ({self.note})" if self.note else "")
        mark = "ok  " if self.passed else "FAIL"
        return (f"{mark} {self.name}: {self.count} comparisons, worst relative error "
                f"{self.worst:.2e} (tolerance {self.tol:.0e})" + (f"; {self.note}" if self.note else "")
                + ("" if self.passed else " at " + self.where))


@dataclass(frozen=True)
class SampledCheck(CheckResult):
    """A check with a verdict rather than an error: ok, WARN (passes), FAIL or skip (passes)."""

    status: str = "ok"
    message: str = ""

    @property
    def passed(self) -> bool:
        return self.status != "FAIL"

    @property
    def verdict(self) -> str:
        return self.status.lower()

    def summary(self) -> dict:
        """A verdict compares nothing: comparisons null; worst and tolerance are the fast-mode
        gain and its bound where the verdict has them (else null)."""
        out = dict(super().summary(), comparisons=None, message=self.message)
        if self.verdict == "skip":
            out.update(worst=None, tolerance=None)
        return out

    def line(self) -> str:
        mark = {"ok": "ok  ", "skip": "--  "}.get(self.status, self.status)
        return f"{mark} {self.name}: {self.message}"


@dataclass(frozen=True)
class VerifyReport:
    name: str
    points: int
    checks: tuple[CheckResult, ...]

    @property
    def passed(self) -> bool:
        ran = [c for c in self.checks if c.applicable]
        return bool(ran) and all(c.passed for c in ran)

    @property
    def warned(self) -> list[CheckResult]:
        """The checks that passed with a warning (verify --strict fails on them)."""
        return [c for c in self.checks if c.verdict == "warn"]

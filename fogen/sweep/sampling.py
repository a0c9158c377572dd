"""Sampling the cases of a sweep: grid, random or Latin hypercube, from a seed.

Every value is the inverse CDF F^-1(u) of one uniform u in (0, 1):

    choices v_1..v_m   v_{floor(u m) + 1}              (a list or a grid in the YAML)
    uniform [a, b]     a + u (b - a)
    loguniform [a, b]  a (b / a)^u                     (0 < a < b)
    normal (mu, sd)    mu + sd Phi^-1(u)               (statistics.NormalDist.inv_cdf)

random: case j, parameter i uses the (j P + i)-th draw of random.Random(seed)
        (Mersenne Twister; Python guarantees the sequence of random() for a seed),
        so the first N cases do not change when N grows.
lhs:    for each parameter in order, a permutation pi of 0..N-1 (Fisher-Yates on the same
        random() draws: only random() has a sequence Python promises to keep) and
        u_j = (pi(j) + U_j) / N: each of the N strata [k/N, (k+1)/N) holds one u.
grid:   the Cartesian product of the parameters' values, the first parameter varying
        slowest (only lists and grids).

Sampled (not listed) values are rounded to 12 significant digits, so that a one-ulp
difference between two machines' log/exp does not change a case's hash.
"""

from __future__ import annotations

import itertools
import math
import random
import statistics
from dataclasses import dataclass
from typing import Sequence

SAMPLINGS = ("grid", "random", "lhs")
MAX_CASES = 1_000_000
_DIGITS = 12
_TINY = 2.0 ** -60          # u = 0 (possible from random()) is moved to here: Phi^-1(0) is -inf


@dataclass(frozen=True)
class Domain:
    """Where one parameter's values come from. kind: choices | uniform | loguniform | normal."""

    kind: str
    values: tuple[float, ...] = ()      # choices
    low: float = math.nan               # uniform, loguniform
    high: float = math.nan
    mean: float = math.nan              # normal
    sd: float = math.nan

    @property
    def finite(self) -> bool:
        return self.kind == "choices"

    def ppf(self, u: float) -> float:
        """F^-1(u) for u in [0, 1)."""
        if self.kind == "choices":
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.kind == "uniform":
            value = self.low + u * (self.high - self.low)
        elif self.kind == "loguniform":
            value = math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        elif self.kind == "normal":
            value = statistics.NormalDist(self.mean, self.sd).inv_cdf(min(max(u, _TINY), 1.0 - _TINY))
        else:
            raise ValueError(f"unknown domain kind {self.kind!r}")
        return _round(value)

    def describe(self) -> str:
        if self.kind == "choices":
            return "{" + ", ".join(f"{v:g}" for v in self.values) + "}"
        if self.kind == "normal":
            return f"normal(mean {self.mean:g}, sd {self.sd:g})"
        return f"{self.kind}[{self.low:g}, {self.high:g}]"


def _round(value: float) -> float:
    return float(f"{value:.{_DIGITS}g}")


def _permutation(n: int, rng: random.Random) -> list[int]:
    """A random permutation of 0..n-1 (Fisher-Yates, j = floor(u (i + 1)) from random())."""
    items = list(range(n))
    for i in range(n - 1, 0, -1):
        j = min(int(rng.random() * (i + 1)), i)
        items[i], items[j] = items[j], items[i]
    return items


def grid_size(domains: Sequence[Domain]) -> int:
    return math.prod(len(d.values) for d in domains)


def sample(names: Sequence[str], domains: Sequence[Domain], sampling: str, n: int | None = None,
           seed: int = 0) -> list[dict[str, float]]:
    """The cases' values, in sweep order: a list of {name: value}."""
    if len(names) != len(domains):
        raise ValueError("one domain per name")
    if sampling == "grid":
        if not all(d.finite for d in domains):
            raise ValueError("grid sampling needs lists or grids only")
        if grid_size(domains) > MAX_CASES:
            raise ValueError(f"the grid has {grid_size(domains)} cases (at most {MAX_CASES})")
        return [dict(zip(names, combo)) for combo in itertools.product(*(d.values for d in domains))]
    if n is None or n < 1:
        raise ValueError(f"{sampling} sampling needs N >= 1")
    rng = random.Random(seed)
    if sampling == "random":
        return [{name: d.ppf(rng.random()) for name, d in zip(names, domains)} for _ in range(n)]
    if sampling == "lhs":
        columns = []
        for d in domains:
            strata = _permutation(n, rng)
            columns.append([d.ppf((k + rng.random()) / n) for k in strata])
        return [{name: column[j] for name, column in zip(names, columns)} for j in range(n)]
    raise ValueError(f"unknown sampling {sampling!r}; expected one of {', '.join(SAMPLINGS)}")

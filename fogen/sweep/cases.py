"""A case: one frozen assignment of values to quantities, and its hash.

The hash names the case in results files and across processes, machines and
Python versions: sha256 of the canonical JSON of the values,

    json.dumps({name: float(value)}, sort_keys=True, separators=(",", ":"), allow_nan=False)

Floats are written by Python's shortest round-trip repr (the same text on every
IEEE-754 machine since Python 3.1), integers are first turned into floats (2 and
2.0 are one case), and key order does not matter. What the results also depend
on (the spec, t_end, the metric settings, fogen's version) is the sweep's
context, recorded once per results folder (fogen/sweep/results.py).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Mapping


def canonical_json(values: Mapping[str, float]) -> str:
    """The text the case hash is taken of."""
    return json.dumps({str(k): float(v) for k, v in values.items()}, sort_keys=True,
                      separators=(",", ":"), allow_nan=False)


def case_hash(values: Mapping[str, float]) -> str:
    return hashlib.sha256(canonical_json(values).encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class Case:
    """Quantity name -> value (floats), immutable; `hash` is case_hash(values)."""

    items: tuple[tuple[str, float], ...]
    hash: str = field(default="", compare=False)

    def __post_init__(self):
        for name, value in self.items:
            if not math.isfinite(value):
                raise ValueError(f"case value {name} = {value} is not finite")
        object.__setattr__(self, "hash", case_hash(dict(self.items)))

    @classmethod
    def of(cls, values: Mapping[str, float]) -> Case:
        return cls(tuple(sorted((str(k), float(v)) for k, v in values.items())))

    @property
    def values(self) -> dict[str, float]:
        return dict(self.items)

    def merged(self, other: Mapping[str, float]) -> Case:
        """This case with more quantities set (other wins on a shared name)."""
        return Case.of({**self.values, **other})

    def __repr__(self) -> str:
        return f"Case({self.hash[:12]}: {', '.join(f'{k}={v!r}' for k, v in self.items)})"

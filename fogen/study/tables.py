"""One run's CSV file as read back from disk.

Every number and figure of the study comes from these tables, read with the
simulator's own reader (fogen.simulation.simulate.read_csv), never from in-memory
arrays of the simulation, so nothing can come from stale data. Each table keeps the
sha256 of the bytes it was read from: the figures record it in their PNG metadata.
Table.load reads the file once: the sha256 and the parsed rows come from the same bytes.
"""

from __future__ import annotations

import hashlib
import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """The simulator's own reader (`fogen.simulation.simulate.read_csv`)."""
    from fogen.simulation.simulate import read_csv as reader

    return reader(Path(path))


def parse_csv(raw: bytes) -> tuple[list[str], np.ndarray]:
    """The simulator's own parser (`fogen.simulation.outputs.parse_csv`) on a CSV file's bytes."""
    from fogen.simulation.outputs import parse_csv as parser

    return parser(io.StringIO(raw.decode(), newline=""))


def sha256_file(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class Table:
    """One run's CSV as read back from disk, with the sha256 of the bytes read.
    Columns: t, x1..xn, u, r, dr, d, z1..zn, alpha1..alpha_{n-1}, then the estimates."""

    path: Path
    sha256: str
    columns: list[str]
    data: np.ndarray

    @classmethod
    def load(cls, path: Path) -> Table:
        path = Path(path)
        raw = path.read_bytes()              # the one read of the file: sha256 and rows from these bytes
        digest = hashlib.sha256(raw).hexdigest()
        columns, data = parse_csv(raw)
        data = np.atleast_2d(np.asarray(data, dtype=float))
        if data.shape[1] != len(columns):
            raise ValueError(f"{path}: {data.shape[1]} values per row for {len(columns)} columns")
        return cls(path, digest, list(columns), data)

    def col(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    @property
    def t(self) -> np.ndarray:
        return self.col("t")

    @property
    def n(self) -> int:
        return sum(1 for c in self.columns if re.fullmatch(r"x\d+", c))

    @property
    def X(self) -> np.ndarray:
        return np.column_stack([self.col(f"x{i}") for i in range(1, self.n + 1)])

    @property
    def est_names(self) -> list[str]:
        """The estimate columns: everything after z_n and alpha_{n-1}."""
        last = f"alpha{self.n - 1}" if self.n > 1 else f"z{self.n}"
        return self.columns[self.columns.index(last) + 1:]

    @property
    def source(self) -> str:
        return f"{self.path.name} sha256={self.sha256}"

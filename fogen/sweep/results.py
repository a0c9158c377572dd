"""Sweep results on disk: Parquet rows keyed by case hash, resumable.

    DIR/sweep.json           the context the rows depend on (spec hash, t_end, metric
                             settings, evaluator, fogen version) and the sweep's description
    DIR/rows/part-*.parquet  every row received, appended in parts (each written to a
                             temporary name and renamed: a part is whole or absent)
    DIR/results.parquet      the sweep's rows in case order (column `index`), written at the end
    DIR/results.csv          the same, with --csv

`--resume` reads the parts, skips the cases whose hash has a row, and refuses a folder
whose context differs (other spec, t_end, metrics or fogen version). Without --resume a
folder that already holds a sweep is refused, so nothing is overwritten by accident.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Iterable, Sequence

from fogen.core.cache import replace_atomically
from fogen.core.errors import FogenError
from fogen.sweep.cases import Case
from fogen.sweep.evaluate import Row

MANIFEST = "sweep.json"
ROWS = "rows"
TEXT_COLUMNS = ("case_hash", "status", "message")


def _pa():
    import pyarrow as pa
    import pyarrow.parquet as pq

    return pa, pq


def write_json(path: Path, data: dict) -> None:
    def write(tmp):
        with open(tmp, "w") as fh:
            json.dump(data, fh, indent=2, sort_keys=True)
            fh.write("\n")

    replace_atomically(path, write)


def table_of(records: Sequence[dict], columns: Sequence[str]):
    """A pyarrow Table with `columns`: text columns as strings, `index` as int64, the rest float64."""
    pa, _ = _pa()
    arrays = {}
    for col in columns:
        values = [r.get(col) for r in records]
        if col in TEXT_COLUMNS:
            arrays[col] = pa.array([("" if v is None else str(v)) for v in values], pa.string())
        elif col == "index":
            arrays[col] = pa.array(values, pa.int64())
        else:
            arrays[col] = pa.array([math.nan if v is None else float(v) for v in values], pa.float64())
    return pa.table(arrays)


def write_parquet(path: Path, records: Sequence[dict], columns: Sequence[str]) -> None:
    _, pq = _pa()
    table = table_of(records, columns)
    replace_atomically(path, lambda tmp: pq.write_table(table, tmp))


def write_csv(path: Path, records: Sequence[dict], columns: Sequence[str]) -> None:
    """CSV with repr(float) numbers ('nan' for NaN), one line per row."""
    import csv

    def write(tmp):
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(columns)
            for r in records:
                w.writerow([r.get(c) if c in TEXT_COLUMNS or c == "index" else _number(r.get(c))
                            for c in columns])

    replace_atomically(path, write)


def _number(value) -> str:
    return repr(math.nan if value is None else float(value))


def read_records(path: Path) -> list[dict]:
    _, pq = _pa()
    return pq.read_table(path).to_pylist()


class ResultStore:
    """The rows of one sweep folder. add() buffers; a part is written every
    `flush_rows` rows or `flush_seconds` seconds, and on flush()/finish()."""

    def __init__(self, out_dir: str | os.PathLike[str], context: dict, describe: dict | None = None,
                 resume: bool = False, flush_rows: int = 256, flush_seconds: float = 10.0):
        self.dir = Path(out_dir)
        self.rows_dir = self.dir / ROWS
        self.context = json.loads(json.dumps(context))        # as it reads back from JSON
        self.flush_rows, self.flush_seconds = flush_rows, flush_seconds
        self._buffer: list[dict] = []
        self._last_flush = time.monotonic()
        self._parts = 0
        manifest = self.dir / MANIFEST
        if manifest.exists():
            if not resume:
                raise FogenError(f"{self.dir} already holds a sweep ({MANIFEST}): pass --resume to continue it, "
                                 "or choose another -o")
            self._check(manifest)
        elif self.rows_dir.exists() and any(self.rows_dir.glob("part-*.parquet")):
            raise FogenError(f"{self.rows_dir} holds rows but {manifest} is missing: choose another -o")
        try:
            self.rows_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise FogenError(f"cannot create the results folder {self.rows_dir}: {exc.strerror or exc}") from None
        if not manifest.exists():
            write_json(manifest, {"context": self.context, "sweep": describe or {}})
        self.known: dict[str, dict] = self._read_parts()

    def _check(self, manifest: Path) -> None:
        try:
            saved = json.loads(manifest.read_text())["context"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise FogenError(f"{manifest}: not a fogen sweep manifest ({exc})") from None
        for key in sorted(set(saved) | set(self.context)):
            if saved.get(key) != self.context.get(key):
                raise FogenError(f"{manifest}: the rows there were made with {key} = {saved.get(key)!r}, this "
                                 f"sweep has {self.context.get(key)!r}: --resume needs the same spec and "
                                 "settings (choose another -o)")

    def _read_parts(self) -> dict[str, dict]:
        known: dict[str, dict] = {}
        for part in sorted(self.rows_dir.glob("part-*.parquet")):
            for record in read_records(part):
                known.setdefault(record["case_hash"], record)
        return known

    def done(self, case: Case) -> bool:
        return case.hash in self.known

    def add(self, row: Row) -> bool:
        """Record a row; False (and nothing recorded) if its case already has one."""
        if row.case_hash in self.known:
            return False
        record = row.record()
        self.known[row.case_hash] = record
        self._buffer.append(record)
        if len(self._buffer) >= self.flush_rows or time.monotonic() - self._last_flush >= self.flush_seconds:
            self.flush()
        return True

    def flush(self) -> None:
        if not self._buffer:
            return
        columns = list(dict.fromkeys(c for r in self._buffer for c in r))
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._parts:05d}.parquet"
        write_parquet(self.rows_dir / name, self._buffer, columns)
        self._parts += 1
        self._buffer = []
        self._last_flush = time.monotonic()

    def finish(self, cases: Sequence[Case], value_columns: Sequence[str], metric_columns: Sequence[str],
               csv: bool = False) -> list[dict]:
        """Write results.parquet (and results.csv): one row per case, in case order."""
        self.flush()
        records = self.records(cases)
        columns = ["index", "case_hash", "status", *value_columns, *metric_columns, "message", "seconds"]
        write_parquet(self.dir / "results.parquet", records, columns)
        if csv:
            write_csv(self.dir / "results.csv", records, columns)
        return records

    def records(self, cases: Iterable[Case]) -> list[dict]:
        out = []
        for index, case in enumerate(cases):
            record = self.known.get(case.hash)
            if record is not None:
                out.append({"index": index, **record})
        return out

"""Sweep results on disk: Parquet rows keyed by case hash, resumable.

    DIR/sweep.json           the context the rows depend on (spec hash, t_end, metric
                             settings, evaluator, fogen version) and the sweep's description
    DIR/rows/part-*.parquet  every row received, appended in parts (each written to a
                             temporary name and renamed: a part is whole or absent)
    DIR/results.parquet      the sweep's rows in case order (column `index`), written at the end
    DIR/results.csv          the same, with --csv

`--resume` reads the parts, skips the cases whose hash has a row, runs again the cases
whose row has status error (the cause, a missing compiler say, may have been fixed; the
newer row wins), and refuses a folder whose context differs (other spec, t_end, metrics
or fogen version). Without --resume a folder that already holds a sweep is refused, and
so is, with or without it, an existing folder that is not empty and holds no sweep.json:
nothing is overwritten by accident. A damaged sweep.json or part is refused (one line).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Iterable, Sequence

from fogen.core.files import replace_atomically, write_atomic
from fogen.core.errors import FogenError, one_line
from fogen.sweep.cases import Case
from fogen.sweep.evaluate import STATUSES, Row

MANIFEST = "sweep.json"
ROWS = "rows"
TEXT_COLUMNS = ("case_hash", "status", "message")


def _pa():
    import pyarrow as pa
    import pyarrow.parquet as pq

    return pa, pq


def write_json(path: Path, data: dict) -> None:
    write_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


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
    replace_atomically(path, lambda fh: pq.write_table(table, fh))


def write_csv(path: Path, records: Sequence[dict], columns: Sequence[str]) -> None:
    """CSV with repr(float) numbers ('nan' for NaN), one line per row."""
    import csv

    def write(fh):
        w = csv.writer(fh)
        w.writerow(columns)
        for r in records:
            w.writerow([r.get(c) if c in TEXT_COLUMNS or c == "index" else _number(r.get(c)) for c in columns])

    replace_atomically(path, write, text=True)


def result_columns(value_columns: Sequence[str], metric_columns: Sequence[str]) -> list[str]:
    return ["index", "case_hash", "status", *value_columns, *metric_columns, "message", "seconds"]


def _canonical(records: Sequence[dict]) -> str:
    """Records as comparable text (NaN equal to NaN; text columns as written)."""
    return json.dumps([{k: ("" if v is None else v) if k in TEXT_COLUMNS else
                        (None if v is None or (isinstance(v, float) and math.isnan(v)) else v)
                        for k, v in r.items()} for r in records], sort_keys=True)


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
        elif self.dir.is_dir() and any(self.dir.iterdir()):
            raise FogenError(f"{self.dir} is not empty and holds no {MANIFEST}: it is not a fogen sweep folder, "
                             "and nothing in it is replaced (choose a new or empty -o)")
        try:
            self.rows_dir.mkdir(parents=True, exist_ok=True)
            if not manifest.exists():
                write_json(manifest, {"context": self.context, "sweep": describe or {}})
        except OSError as exc:
            raise FogenError(f"cannot create the results folder {self.rows_dir}: {exc.strerror or exc}") from None
        self.known: dict[str, dict] = self._read_parts()
        #: cases whose row from an earlier run is an error: run again (their new row replaces it)
        self.retry: set[str] = {h for h, record in self.known.items() if record.get("status") == "error"}

    def _check(self, manifest: Path) -> None:
        try:
            saved = json.loads(manifest.read_text())["context"]
            if not isinstance(saved, dict):
                raise TypeError(f"its context is a {type(saved).__name__}, not a mapping")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise FogenError(f"{manifest}: not a fogen sweep manifest ({exc})") from None
        for key in sorted(set(saved) | set(self.context), key=str):
            if saved.get(key) != self.context.get(key):
                raise FogenError(f"{manifest}: the rows there were made with {key} = {saved.get(key)!r}, this "
                                 f"sweep has {self.context.get(key)!r}: --resume needs the same spec and "
                                 "settings (choose another -o)")

    def _read_parts(self) -> dict[str, dict]:
        """The rows of every part, by case hash: the first row that is not an error, else the
        newest error row (parts sort by the time they were written)."""
        pa, _ = _pa()
        known: dict[str, dict] = {}
        for part in sorted(self.rows_dir.glob("part-*.parquet")):
            try:
                records = read_records(part)
            except (OSError, pa.ArrowException) as exc:
                raise FogenError(f"{part}: not a readable Parquet part ({one_line(exc, 120)}): a damaged "
                                 "sweep folder; remove the part to run its cases again") from None
            for record in records:
                if not isinstance(record.get("case_hash"), str) or record.get("status") not in STATUSES:
                    raise FogenError(f"{part}: not a part of a fogen sweep (no case_hash and status columns): "
                                     "remove it, or choose another -o")
                old = known.get(record["case_hash"])
                if old is None or old["status"] == "error":
                    known[record["case_hash"]] = record
        return known

    def done(self, case: Case) -> bool:
        return case.hash in self.known and case.hash not in self.retry

    def add(self, row: Row) -> bool:
        """Record a row; False (and nothing recorded) if its case already has one (a row
        of an earlier run with status error is replaced once)."""
        if row.case_hash in self.known and row.case_hash not in self.retry:
            return False
        self.retry.discard(row.case_hash)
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
        columns = result_columns(value_columns, metric_columns)
        write_parquet(self.dir / "results.parquet", records, columns)
        if csv:
            write_csv(self.dir / "results.csv", records, columns)
        return records

    def written(self, cases: Sequence[Case], value_columns: Sequence[str], metric_columns: Sequence[str],
                csv: bool = False) -> bool:
        """True when results.parquet (and with csv, results.csv) already hold exactly what
        finish() would write (a resumed sweep with nothing left to run)."""
        self.flush()
        columns = result_columns(value_columns, metric_columns)
        expected = [{c: r.get(c) for c in columns} for r in self.records(cases)]
        pa, _ = _pa()
        try:
            saved = read_records(self.dir / "results.parquet")
        except (OSError, pa.ArrowException):          # missing or unreadable: written again
            return False
        return (_canonical(saved) == _canonical(expected) and [list(r) for r in saved[:1]] == [columns]
                and (not csv or (self.dir / "results.csv").is_file()))

    def records(self, cases: Iterable[Case]) -> list[dict]:
        out = []
        for index, case in enumerate(cases):
            record = self.known.get(case.hash)
            if record is not None:
                out.append({"index": index, **record})
        return out

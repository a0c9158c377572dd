"""What `fogen simulate` writes: the run's table, its sidecar `<table>.json` and the PNG plots,
each through fogen.core.files (a temporary file beside it, then a rename: a planted symlink is
replaced, a failed write leaves the old file; the table and its sidecar are replaced together).

The table, one row per logged node and the columns of SimulationResult.columns, in one of
LOG_FORMATS (`fogen simulate --format`):

    csv       text; every value as Python's repr (the shortest text that reads back to the
              same double): exact, portable, and the slow one to write for a long run
              (docs/benchmarks.md, section startup)
    npz       numpy's zip of two .npy members, `columns` (unicode) and `data` (float64, rows x
              columns): the exact doubles, written in milliseconds; the same run gives the
              same bytes (stored, not compressed; fixed member dates); np.load(path)
    parquet   Apache Parquet through pyarrow (the `sweep` extra), one float64 column per
              column name: the exact doubles; for pandas, polars, DuckDB, Spark

read_log reads any of them back to (columns, data) with the same doubles.
"""

from __future__ import annotations

import csv
import io
import json
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fogen.core.errors import FogenError
from fogen.core.files import replace_together, save_figure

LOG_FORMATS = ("csv", "npz", "parquet")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)          # the earliest date a zip member can carry: no clock in the bytes

if TYPE_CHECKING:
    from fogen.simulation.simulate import SimulationResult


def write_csv(result: SimulationResult, path: Path) -> Path:
    """The CSV, and beside it `<csv>.json`: mode, h, substeps and the solver. Both are
    replaced together (fogen.core.files): a failed write leaves the old pair as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def rows(fh):
        w = csv.writer(fh)
        w.writerow(result.columns)
        # the rows as csv.writer writes them (repr: the shortest round-trip text), a block at a time
        data = result.data.tolist()
        for k in range(0, len(data), 4096):
            fh.write("".join(",".join(map(repr, row)) + w.dialect.lineterminator for row in data[k:k + 4096]))

    sidecar = json.dumps(result.sidecar(), indent=2, sort_keys=True) + "\n"
    replace_together([(path, rows), (sidecar_path(path), lambda fh: fh.write(sidecar))], text=True)
    return path


def write_log(result: SimulationResult, path: Path, fmt: str = "csv") -> Path:
    """The run's table at `path` in format fmt (LOG_FORMATS), and its sidecar beside it."""
    check_format(fmt)
    if fmt == "csv":
        return write_csv(result, path)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = np.ascontiguousarray(result.data, dtype=np.float64)
    sidecar = (json.dumps(result.sidecar(), indent=2, sort_keys=True) + "\n").encode()
    side = (sidecar_path(path), lambda fh: fh.write(sidecar))
    if fmt == "npz":
        payload = npz_bytes(list(result.columns), data)
        replace_together([(path, lambda fh: fh.write(payload)), side])
    else:
        pq = _parquet()
        import pyarrow as pa

        frame = pa.table({name: data[:, k] for k, name in enumerate(result.columns)})
        replace_together([(path, lambda fh: pq.write_table(frame, fh)), side])
    return path


def npz_bytes(columns: list[str], data: np.ndarray) -> bytes:
    """An .npz of `columns` and `data` whose bytes depend on them only (np.savez stamps the
    members with the clock)."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zf:
        for name, array in (("columns", np.array(columns, dtype=str)), ("data", data)):
            member = io.BytesIO()
            np.lib.format.write_array(member, array, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return out.getvalue()


def read_log(path: Path) -> tuple[list[str], np.ndarray]:
    """(columns, data) of a table write_log wrote, by its suffix (.csv, .npz, .parquet)."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            return [str(c) for c in z["columns"]], np.array(z["data"])
    if path.suffix == ".parquet":
        frame = _parquet().read_table(path)
        return list(frame.column_names), np.column_stack([frame.column(c).to_numpy() for c in frame.column_names])
    return read_csv(path)


def check_format(fmt: str) -> None:
    """Before any work: the format is known and, for parquet, pyarrow imports."""
    if fmt not in LOG_FORMATS:
        raise FogenError(f"unknown log format {fmt!r} (one of {', '.join(LOG_FORMATS)})")
    if fmt == "parquet":
        _parquet()


def _parquet():
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise FogenError("--format parquet needs pyarrow: pip install 'fogen[sweep]' (or use --format npz)") from None
    return pq


def sidecar_path(csv_path: Path) -> Path:
    return Path(f"{csv_path}.json")


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        return parse_csv(fh)


def parse_csv(lines: Iterable[str]) -> tuple[list[str], np.ndarray]:
    """(header, rows) of a CSV that write_csv wrote, from its lines (a file or io.StringIO
    opened with newline="")."""
    rows = list(csv.reader(lines))
    return rows[0], np.array([[float(v) for v in r] for r in rows[1:]])


def plot(result: SimulationResult, out_dir: Path, suffix: str = "") -> list[Path]:
    """PNG plots: states and reference; z_i; u; estimates (figures: fogen.simulation.figures)."""
    from fogen.simulation.figures import figures

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures(result).items():
        paths.append(save_figure(fig, out_dir / f"{result.name}{suffix}_{name}.png", dpi=110))
    return paths

"""What `fogen simulate` writes: the CSV, its sidecar `<csv>.json` and the PNG plots, each
through fogen.core.files (a temporary file beside it, then a rename: a planted symlink is
replaced, a failed write leaves the old file; the CSV and its sidecar are replaced together)."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fogen.core.files import replace_together, save_figure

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

"""Pictures and a summary table of a sweep's rows.

    histograms.png           a histogram of each metric over its finite values (log x when
                             the values span more than two decades)
    vs_<metric>.png          the metric against each swept parameter (one panel each;
                             diverged cases marked on the axis)
    heatmap_<metric>.png     for a 2-D grid: the metric over the two axes
    summary.md               counts by status, and per metric: finite count, min, median,
                             mean, 95th percentile, max, and the case of the worst value
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from fogen.core.files import save_figure
from fogen.sweep.evaluate import STATUSES


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "_-" else "_" for ch in name).strip("_")


def _column(records: Sequence[dict], name: str) -> np.ndarray:
    return np.array([math.nan if r.get(name) is None else float(r[name]) for r in records], dtype=float)


def plot_sweep(records: Sequence[dict], values: Sequence[str], metrics: Sequence[str], out_dir: Path,
               grid_axes: Sequence[tuple[str, Sequence[float]]] = ()) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    diverged = np.array([r.get("status") == "diverged" for r in records], dtype=bool)

    def save(fig, name):
        fig.tight_layout()
        written.append(save_figure(fig, out_dir / name, dpi=100))
        plt.close(fig)

    cols = min(3, len(metrics))
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, metric in zip(axes.flat, metrics):
        y = _column(records, metric)
        finite = np.isfinite(y)
        if finite.any():
            data = y[finite]
            if data.min() > 0 and data.max() / data.min() > 100:
                bins = np.geomspace(data.min(), data.max(), 30)
                ax.set_xscale("log")
            else:
                bins = 30
            ax.hist(data, bins=bins, color="tab:blue", alpha=0.8)
        ax.set(xlabel=metric, ylabel="cases")
        ax.set_title(f"{int(finite.sum())} of {len(y)} finite", fontsize="small")
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    fig.suptitle(f"{len(records)} cases, {int(diverged.sum())} diverged")
    save(fig, "histograms.png")

    for metric in metrics:
        y = _column(records, metric)
        finite = np.isfinite(y)
        cols = min(3, max(1, len(values)))
        rows = math.ceil(len(values) / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
        for ax, name in zip(axes.flat, values):
            x = _column(records, name)
            ax.plot(x[finite], y[finite], ".", ms=4, alpha=0.7)
            if (diverged & ~finite).any():
                floor = np.nanmin(y[finite]) if finite.any() else 0.0
                ax.plot(x[diverged & ~finite], np.full((diverged & ~finite).sum(), floor), "rx", ms=5,
                        label="diverged")
                ax.legend(fontsize="small")
            ax.set(xlabel=name, ylabel=metric)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(values):]:
            ax.set_visible(False)
        save(fig, f"vs_{_safe(metric)}.png")

        if len(grid_axes) == 2:
            (name_a, values_a), (name_b, values_b) = grid_axes
            grid = np.full((len(values_b), len(values_a)), math.nan)
            xa, xb = _column(records, name_a), _column(records, name_b)
            index_a = {v: k for k, v in enumerate(values_a)}
            index_b = {v: k for k, v in enumerate(values_b)}
            for a, b, v in zip(xa, xb, y):
                if a in index_a and b in index_b:
                    grid[index_b[b], index_a[a]] = v
            fig, ax = plt.subplots(figsize=(6, 4.5))
            image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(values_a)), [f"{v:g}" for v in values_a], rotation=45)
            ax.set_yticks(range(len(values_b)), [f"{v:g}" for v in values_b])
            for j, k in zip(*np.nonzero(~np.isfinite(grid))):
                ax.text(k, j, "x", ha="center", va="center", color="red")
            fig.colorbar(image, ax=ax, label=metric)
            ax.set(xlabel=name_a, ylabel=name_b, title=f"{metric} (x: diverged or not measured)")
            save(fig, f"heatmap_{_safe(metric)}.png")
    return written


def _fmt(v: float) -> str:
    return "—" if not np.isfinite(v) else f"{v:.4g}"


def summary_markdown(records: Sequence[dict], values: Sequence[str], metrics: Sequence[str],
                     title: str, notes: Sequence[str] = ()) -> str:
    statuses = [r.get("status", "") for r in records]
    lines = [f"# {title}", ""]
    lines += [f"- {note}" for note in notes]
    lines += [f"- cases: {len(records)}; " + ", ".join(f"{status} {statuses.count(status)}" for status in STATUSES),
              ""]
    lines += ["| parameter | min | max |", "| --- | --- | --- |"]
    for name in values:
        x = _column(records, name)
        lines.append(f"| `{name}` | {_fmt(np.nanmin(x)) if x.size else '—'} | {_fmt(np.nanmax(x)) if x.size else '—'} |")
    lines += ["", "| metric | finite | min | median | mean | p95 | max | case of max |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for metric in metrics:
        y = _column(records, metric)
        finite = y[np.isfinite(y)]
        if finite.size:
            worst = records[int(np.nanargmax(np.where(np.isfinite(y), y, -np.inf)))]
            where = ", ".join(f"{name} = {worst[name]:g}" for name in values)
            stats = [np.min(finite), np.median(finite), np.mean(finite), np.percentile(finite, 95), np.max(finite)]
            lines.append(f"| `{metric}` | {finite.size} | " + " | ".join(_fmt(v) for v in stats) + f" | {where} |")
        else:
            lines.append(f"| `{metric}` | 0 | — | — | — | — | — | — |")
    lines.append("")
    return "\n".join(lines)

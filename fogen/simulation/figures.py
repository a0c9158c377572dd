"""Figures of a closed-loop run, as matplotlib Figure objects.

Built with matplotlib.figure.Figure directly: no pyplot state, no backend
switch, nothing registered globally, so a caller (a notebook, a GUI, the
CLI writing PNGs through `fogen.simulation.simulate.plot`) decides what
happens to them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from fogen.simulation.simulate import SimulationResult

SIZE = (8, 4.5)


def figures(result: SimulationResult) -> dict[str, Figure]:
    """states (with r), errors (z_i), control (u), estimates: name -> Figure."""
    from matplotlib.figure import Figure

    t = result.t
    n = result.n
    out: dict[str, Figure] = {}

    def clip_divergence(ax, series):
        """A run that stopped (diverged) is shown on the range of its samples before the
        blow-up (values within 100x the 90th percentile of |value|), the divergence marked."""
        if not result.stopped or len(t) < 2:
            return
        values = np.vstack([np.asarray(v, dtype=float) for v in series])
        finite = np.abs(values[np.isfinite(values)])
        if finite.size == 0:
            return
        bound = 100.0 * max(float(np.percentile(finite, 90)), 1e-12)
        bad = np.flatnonzero(np.any(~np.isfinite(values) | (np.abs(values) > bound), axis=0))
        k = int(bad[0]) if bad.size else len(t) - 1
        sane = values[:, :max(k, 1)]
        sane = sane[np.isfinite(sane)]
        if sane.size and bad.size:
            lo, hi = float(sane.min()), float(sane.max())
            pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
            ax.set_ylim(lo - pad, hi + pad)
        ax.axvline(t[k], color="red", ls=":", lw=1.2, label=f"diverges (t = {t[k]:.4g}; stopped at {t[-1]:.4g})")

    def new(name: str):
        fig = Figure(figsize=SIZE)
        out[name] = fig
        return fig, fig.subplots()

    fig, ax = new("states")
    for i in range(1, n + 1):
        ax.plot(t, result.column(f"x{i}"), label=f"$x_{i}$")
    ax.plot(t, result.column("r"), "k--", lw=1, label="$r$")
    clip_divergence(ax, [result.column(f"x{i}") for i in range(1, n + 1)] + [result.column("r")])
    ax.set(xlabel="t [s]", title=f"{result.name}: states and reference")
    ax.legend()
    ax.grid(alpha=0.3)

    fig, ax = new("errors")
    for i in range(1, n + 1):
        ax.plot(t, result.column(f"z{i}"), label=f"$z_{i}$")
    clip_divergence(ax, [result.column(f"z{i}") for i in range(1, n + 1)])
    ax.set(xlabel="t [s]", title="virtual errors")
    ax.legend()
    ax.grid(alpha=0.3)

    fig, ax = new("control")
    ax.plot(t, result.column("u"), lw=1)
    clip_divergence(ax, [result.column("u")])
    ax.set(xlabel="t [s]", ylabel="u", title="control input")
    ax.grid(alpha=0.3)
    if result.stopped:
        ax.legend()

    fig, ax = new("estimates")
    for name in result.est_names:
        ax.plot(t, result.column(name), label=name)
    clip_divergence(ax, [result.column(name) for name in result.est_names])
    ax.set(xlabel="t [s]", title="estimates")
    ax.legend(ncol=2, fontsize="small")
    ax.grid(alpha=0.3)

    for fig in out.values():
        fig.tight_layout()
    return out

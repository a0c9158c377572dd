"""Figures of a closed-loop run, as matplotlib Figure objects.

Built with matplotlib.figure.Figure directly: no pyplot state, no backend
switch, nothing registered globally, so a caller (a notebook, a GUI, the
CLI writing PNGs through `fogen.simulation.simulate.plot`) decides what
happens to them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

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

    def new(name: str):
        fig = Figure(figsize=SIZE)
        out[name] = fig
        return fig, fig.subplots()

    fig, ax = new("states")
    for i in range(1, n + 1):
        ax.plot(t, result.column(f"x{i}"), label=f"$x_{i}$")
    ax.plot(t, result.column("r"), "k--", lw=1, label="$r$")
    ax.set(xlabel="t [s]", title=f"{result.name}: states and reference")
    ax.legend()
    ax.grid(alpha=0.3)

    fig, ax = new("errors")
    for i in range(1, n + 1):
        ax.plot(t, result.column(f"z{i}"), label=f"$z_{i}$")
    ax.set(xlabel="t [s]", title="virtual errors")
    ax.legend()
    ax.grid(alpha=0.3)

    fig, ax = new("control")
    ax.plot(t, result.column("u"), lw=1)
    ax.set(xlabel="t [s]", ylabel="u", title="control input")
    ax.grid(alpha=0.3)

    fig, ax = new("estimates")
    for name in result.est_names:
        ax.plot(t, result.column(name), label=name)
    ax.set(xlabel="t [s]", title="estimates")
    ax.legend(ncol=2, fontsize="small")
    ax.grid(alpha=0.3)

    for fig in out.values():
        fig.tight_layout()
    return out

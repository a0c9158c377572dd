"""The study's figures: what each one shows, how it is drawn, and its PNG metadata.

FIGURES lists every figure: the paper's 15 (named by the paper's labels) and ours
(rho, chaos check, sweep, eps_min remedy). draw_figure() draws from the tables the
study loaded once (fogen.study.loaded; a path given instead is read here), on a
matplotlib Figure with an Agg canvas (no pyplot, no global backend switch), and saves
a PNG whose text chunk "Source" names every CSV with its sha256; png_text() and
parse_source() read it back. ctx carries what the study computed once and a figure
shows: the rho series ("rho_series") and the sweep rows ("sweep").
"""

from __future__ import annotations

import re
import struct
import textwrap
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fogen.core.files import save_figure
from fogen.simulation.metrics import last_quarter
from fogen.study.metrics import separation, sweep_rows
from fogen.study.rho import RHO_RUNS, rho_analysis
from fogen.study.runs import OUTSIDE_THEOREM_1, PROPOSED, RUNS, VARIANT
from fogen.study.tables import Table
from fogen.study.thresholds import CHAOS_DELTA, CHAOS_SEPARATION, SMOOTH_TV, ZERO_TOL


@dataclass(frozen=True)
class FigureDef:
    id: str                        # file stem
    paper: str                     # "Fig. 1 (fig:x1x2nou)", "" for figures of our own
    caption: str
    runs: tuple[str, ...]          # CSV files it is drawn from
    draw: Callable                 # draw(fig, tables: dict[run_id, Table], ctx) -> None


@dataclass(frozen=True)
class FigureOut:
    fig: FigureDef
    path: Path
    source: str                    # the PNG's "Source" text


# --- drawing ---------------------------------------------------------------------------

def _time_plot(fig, tables, series, ylabel="", logy=False, symlog=False):
    ax = fig.add_subplot()
    for run_id, column, label, style in series:
        tab = tables[run_id]
        ax.plot(tab.t, tab.col(column), style, lw=1, label=label)
    ax.set(xlabel="t [s]", ylabel=ylabel)
    if symlog:
        ax.set_yscale("symlog", linthresh=1.0)
    if logy:
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return ax


def _draw_states(run_id, symlog=False):
    def draw(fig, tables, ctx):
        tab = tables[run_id]
        _time_plot(fig, tables, [(run_id, f"x{i}", f"$x_{i}$", "-") for i in range(1, tab.n + 1)],
                   symlog=symlog)
    return draw


def _draw_columns(run_id, cols, labels, ylabel=""):
    def draw(fig, tables, ctx):
        _time_plot(fig, tables, [(run_id, c, lab, "-") for c, lab in zip(cols, labels)], ylabel)
    return draw


def _est_label(name: str) -> str:
    """theta_v2_1 -> $\\hat\\theta_{v,2}[1]$ (the estimate layout of fogen.design.model)."""
    m = re.fullmatch(r"theta_v(\d+)_(\d+)", name)
    return rf"$\hat\theta_{{v,{m.group(1)}}}[{m.group(2)}]$" if m else name


def _draw_estimates(run_id, names):
    def draw(fig, tables, ctx):
        tab = tables[run_id]
        cols = [c for c in tab.est_names if any(c.startswith(p) for p in names)]
        _time_plot(fig, tables, [(run_id, c, _est_label(c), "-") for c in cols])
    return draw


def _draw_compare(column, variant, ylabel):
    def draw(fig, tables, ctx):
        _time_plot(fig, tables, [("ex1_track_sg", column, PROPOSED, "-"),
                                 (f"ex1_track_{variant}", column, VARIANT[variant], "-")], ylabel)
        fig.axes[0].lines[1].set_alpha(0.7)
    return draw


def _draw_phase(run_id):
    def draw(fig, tables, ctx):
        tab = tables[run_id]
        ax = fig.add_subplot(projection="3d")
        X = tab.X
        ax.plot(X[:, 0], X[:, 1], X[:, 2], lw=0.6)
        ax.scatter([X[0, 0]], [X[0, 1]], [X[0, 2]], color="green", s=40, label="initial state x(0)", depthshade=False)
        ax.scatter([0], [0], [0], color="red", s=40, label="origin", depthshade=False)
        ax.set(xlabel="$x_1$", ylabel="$x_2$", zlabel="$x_3$")
        ax.legend(fontsize="small")
    return draw


def _draw_rho(run_id):
    def draw(fig, tables, ctx):
        if "rho_series" in ctx:           # the study's, computed once
            series = ctx["rho_series"][run_id]
        else:
            ctrl, theta = ctx["ctrl"][run_id]
            series = rho_analysis(ctrl, theta, tables[run_id])
        axes = fig.subplots(len(series), 2, squeeze=False)
        for row, s in zip(axes, series):
            k = s.index
            lq = last_quarter(s.t)
            windows = ((row[0], s.after_start, "whole run"), (row[1], lq, "last quarter"))
            for ax, sel, title in windows:
                w = s.window(sel & (np.arange(s.t.size) > 0))
                on = sel[s.error_nodes]
                ax.plot(s.t[sel], s.rho[sel], lw=0.8, label=rf"$\rho_{k}$ = CR $- D^\alpha\alpha_{k}$")
                ax.plot(s.t[sel], s.rho_hat[sel], lw=1.2, label=rf"$\hat\rho_{k}$")
                ax.plot(s.t[s.error_nodes[on]], s.error[on], lw=0.8, color="0.4",
                        label=r"L1 error estimate $|D_h - D_{2h}|$")
                state = "resolved" if w.resolved else "NOT resolved"
                ax.set(xlabel="t [s]", title=f"{title}: rho {state} (L1 error {w.ratio:.0%} of sup |rho|)")
                ax.grid(alpha=0.3)
            row[0].set_yscale("symlog", linthresh=1e-2)
            row[0].legend(fontsize="small")
    return draw


def _draw_chaos(fig, tables, ctx):
    a, b = tables["chua_uncontrolled"], tables["chua_uncontrolled_perturbed"]
    tt, sep = separation(a.t, a.X, b.t, b.X)
    ax = fig.add_subplot()
    ax.semilogy(tt, np.maximum(sep, 1e-300), lw=1, label="|x_a(t) - x_b(t)|")
    ax.axhline(CHAOS_SEPARATION, color="k", ls="--", lw=0.8, label=f"CHAOS_SEPARATION = {CHAOS_SEPARATION:g}")
    ax.set(xlabel="t [s]", ylabel="separation")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")


def _draw_sweep(fig, tables, ctx):
    if "sweep" in ctx:                    # the study's rows, computed once: those of the runs drawn
        rows = [r for r in ctx["sweep"] if r["id"] in tables]
    else:
        rows = sweep_rows(tables, ctx.get("runs", RUNS))
    axes = fig.subplots(1, 2)
    for ax, key, thr, name in ((axes[0], "u_tv_lq", SMOOTH_TV, "total variation of u per second"),
                               (axes[1], "z1_lq", ZERO_TOL, "max |z1|")):
        for h in sorted({r["h"] for r in rows}):
            sg = sorted((r for r in rows if r["h"] == h and r["robust"] == "sg"), key=lambda r: r["a"])
            if sg:
                ax.plot([r["a"] for r in sg], [max(r[key], 1e-300) for r in sg], "o-", label=f"{PROPOSED}, h = {h:g}")
            for r in rows:
                if r["h"] == h and r["robust"] == "sign":
                    ax.axhline(max(r[key], 1e-300), ls=":", lw=1, color=ax.lines[-1].get_color() if sg else None,
                               label=f"{VARIANT['sign']}, h = {h:g}")
        ax.axhline(thr, color="k", ls="--", lw=0.8, label=f"threshold {thr:g}")
        ax.set(xscale="log", yscale="log", xlabel="a  (eps = exp(-a t))", title=f"{name} (last quarter)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize="x-small")


def _draw_epsmin(fig, tables, ctx):
    axes = fig.subplots(2, 1, sharex=True)
    for ax, col in zip(axes, ("u", "z1")):
        for run_id, label in (("ex1_track_sg", PROPOSED), ("ex1_track_sg_epsmin", f"eps_min = 1e-3 ({OUTSIDE_THEOREM_1})")):
            tab = tables[run_id]
            ax.plot(tab.t, tab.col(col), lw=0.8, label=label)
        ax.set(ylabel=col)
        ax.grid(alpha=0.3)
    axes[-1].set(xlabel="t [s]")
    axes[0].legend(fontsize="small")


# --- the figures ------------------------------------------------------------------------

FIGURES: tuple[FigureDef, ...] = (
    FigureDef("fig01_x1x2nou", "Fig. 1 (fig:x1x2nou)", "The state variables of the uncontrolled system "
              "(Example 1, u = 0); symmetric-log axis.", ("ex1_uncontrolled",), _draw_states("ex1_uncontrolled", symlog=True)),
    FigureDef("fig02_yz2_d", "Fig. 2 (fig:yz2_d)", "The system output y = x1 = z1 and virtual error z2 "
              "(stabilisation, r = 0).", ("ex1_stab",),
              _draw_columns("ex1_stab", ("z1", "z2"), ("$y = x_1 = z_1$", "$z_2$"))),
    FigureDef("fig03_thetas_d", "Fig. 3 (fig:thetas_d)", "The estimates theta_hat_{v,1} and theta_hat_{v,2} "
              "(stabilisation).", ("ex1_stab",), _draw_estimates("ex1_stab", ("theta_v",))),
    FigureDef("fig04_Dsrhos_d", "Fig. 4 (fig:Dsrhos_d)", "The estimates D_hat and rho_hat_1 (stabilisation).",
              ("ex1_stab",), _draw_columns("ex1_stab", ("D", "rho1"), (r"$\hat D$", r"$\hat\rho_1$"))),
    FigureDef("fig05_u_d", "Fig. 5 (fig:u_d)", "The control input u (stabilisation).", ("ex1_stab",),
              _draw_columns("ex1_stab", ("u",), ("$u$",), "u")),
    FigureDef("fig06_comu", "Fig. 6 (fig:comu)", f"The control input u: {PROPOSED} vs the {VARIANT['sign']} "
              "(tracking r = sin(0.5 t)).", ("ex1_track_sg", "ex1_track_sign"), _draw_compare("u", "sign", "u")),
    FigureDef("fig07_comz1", "Fig. 7 (fig:comz1)", f"The tracking error z1: {PROPOSED} vs the {VARIANT['sign']}.",
              ("ex1_track_sg", "ex1_track_sign"), _draw_compare("z1", "sign", "$z_1$")),
    FigureDef("fig08_comz2", "Fig. 8 (fig:comz2)", f"The virtual error z2: {PROPOSED} vs the {VARIANT['sign']}.",
              ("ex1_track_sg", "ex1_track_sign"), _draw_compare("z2", "sign", "$z_2$")),
    FigureDef("fig09_ncomu", "Fig. 9 (fig:ncomu)", f"The control input u: {PROPOSED} vs the {VARIANT['atan10']}.",
              ("ex1_track_sg", "ex1_track_atan10"), _draw_compare("u", "atan10", "u")),
    FigureDef("fig10_ncomz1", "Fig. 10 (fig:ncomz1)", f"The tracking error z1: {PROPOSED} vs the {VARIANT['atan10']}.",
              ("ex1_track_sg", "ex1_track_atan10"), _draw_compare("z1", "atan10", "$z_1$")),
    FigureDef("fig11_ncomz2", "Fig. 11 (fig:ncomz2)", f"The virtual error z2: {PROPOSED} vs the {VARIANT['atan10']}.",
              ("ex1_track_sg", "ex1_track_atan10"), _draw_compare("z2", "atan10", "$z_2$")),
    FigureDef("fig12_nx1x2x3nou100_d", "Fig. 12 (fig:nx1x2x3nou100_d)", "The state variables of the uncontrolled "
              "Chua-Hartley system, green dot: initial condition, red dot: the origin.", ("chua_uncontrolled",),
              _draw_phase("chua_uncontrolled")),
    FigureDef("fig13_nx1x2x3u_d", "Fig. 13 (fig:nx1x2x3u_d)", "The state variables of Chua-Hartley under the "
              "proposed control, green dot: initial condition, red dot: the origin.", ("chua_controlled",),
              _draw_phase("chua_controlled")),
    FigureDef("fig14_nz2z3_d", "Fig. 14 (fig:nz2z3_d)", "The virtual errors z2 and z3 (Chua-Hartley).",
              ("chua_controlled",), _draw_columns("chua_controlled", ("z2", "z3"), ("$z_2$", "$z_3$"))),
    FigureDef("fig15_nu_d", "Fig. 15 (fig:nu_d)", "The control input u of Chua-Hartley.", ("chua_controlled",),
              _draw_columns("chua_controlled", ("u",), ("$u$",), "u")),
    *(FigureDef(f"rho_{run_id}", "", f"rho_(i-1)(t) = CR_(i-1)(t) - D^a alpha_(i-1)(t) (chain-rule "
                f"approximation minus the L1 Caputo derivative of the sampled alpha_(i-1)), the L1 error "
                f"estimate abs(D_h - D_2h), and rho_hat_(i-1)(t) (an integral of z_i, not a bound on abs(rho)), "
                f"run {run_id}.", (run_id,), _draw_rho(run_id))
      for run_id in RHO_RUNS),
    FigureDef("chaos_separation", "", f"Chaos check: separation of two uncontrolled Chua-Hartley runs from x(0) "
              f"and x(0) + [{CHAOS_DELTA:g}, 0, 0].", ("chua_uncontrolled", "chua_uncontrolled_perturbed"), _draw_chaos),
    FigureDef("sweep", "", "Chattering sweep (tracking): total variation of u per second and max |z1| over the "
              "last quarter against a (eps = exp(-a t)) for h = 0.01 and 0.005; dotted: the sign variant.",
              tuple(r.id for r in RUNS if r.group == "sweep"), _draw_sweep),
    FigureDef("epsmin_remedy", "", f"The eps_min = 1e-3 remedy ({OUTSIDE_THEOREM_1}): u and z1 against the "
              "proposed sg with eps = exp(-a t) (tracking).", ("ex1_track_sg", "ex1_track_sg_epsmin"), _draw_epsmin),
)


def drawable(fig_def: FigureDef, have_csv: set[str], have_ctrl: set[str]) -> bool:
    """Whether the figure can be drawn: all its CSV files (the sweep: any of them), and
    for a rho figure the derived controller of its run."""
    have = [r in have_csv for r in fig_def.runs]
    if not (any(have) if fig_def.id == "sweep" else all(have)):
        return False
    return not (fig_def.id.startswith("rho_") and fig_def.runs[0] not in have_ctrl)


def _wrap(text: str, width: int = 110) -> str:
    return "\n".join(textwrap.wrap(text, width))


def draw_figure(fig_def: FigureDef, tables: Mapping[str, Table | Path], out_path: Path,
                ctx: dict | None = None) -> FigureOut:
    """Draw the figure from its runs' tables (run id -> Table as loaded by the study, or the
    path of its CSV, read here) and save a PNG whose text chunk "Source" names every CSV
    with its sha256."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    tables = {run_id: tab if isinstance(tab, Table) else Table.load(tab)
              for run_id, tab in ((r, tables[r]) for r in fig_def.runs if r in tables)}
    missing = [r for r in fig_def.runs if r not in tables]
    if missing and fig_def.id != "sweep":
        raise ValueError(f"{fig_def.id}: no CSV for {', '.join(missing)}")
    source = "; ".join(tab.source for tab in tables.values())
    big = fig_def.id.startswith(("rho_", "sweep", "epsmin"))
    fig = Figure(figsize=(11, 6.5) if big else (8, 5))
    FigureCanvasAgg(fig)
    fig_def.draw(fig, tables, ctx or {})
    fig.suptitle(_wrap(fig_def.paper + ("  " if fig_def.paper else "") + fig_def.caption,
                       140 if big else 100), fontsize=9)
    fig.tight_layout()
    out_path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out_path, dpi=100, metadata={"Source": source, "Title": fig_def.caption,
                                                  "Software": "fogen paper (matplotlib)"})
    return FigureOut(fig_def, out_path, source)


# --- PNG metadata -----------------------------------------------------------------------

def png_text(path: Path) -> dict[str, str]:
    """The tEXt / zTXt / iTXt chunks of a PNG file (raises ValueError if it is not a PNG)."""
    raw = Path(path).read_bytes()
    if raw[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path} is not a PNG file")
    out, pos = {}, 8
    while pos + 8 <= len(raw):
        length, kind = struct.unpack(">I4s", raw[pos:pos + 8])
        body = raw[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"tEXt":
            key, _, value = body.partition(b"\0")
            out[key.decode("latin-1")] = value.decode("latin-1")
        elif kind == b"zTXt":
            key, _, rest = body.partition(b"\0")
            out[key.decode("latin-1")] = zlib.decompress(rest[1:]).decode("latin-1")
        elif kind == b"iTXt":
            key, _, rest = body.partition(b"\0")
            flag, rest = rest[0], rest[2:]
            _lang, _, rest = rest.partition(b"\0")
            _tkey, _, text = rest.partition(b"\0")
            out[key.decode("latin-1")] = (zlib.decompress(text) if flag else text).decode("utf-8")
        elif kind == b"IEND":
            break
    return out


def parse_source(text: str) -> dict[str, str]:
    """'a.csv sha256=HEX; b.csv sha256=HEX' -> {'a.csv': HEX, 'b.csv': HEX}."""
    out = {}
    for part in filter(None, (p.strip() for p in text.split(";"))):
        name, _, digest = part.partition(" sha256=")
        out[name] = digest
    return out

"""`fogen show`: the derived design, readable as text or as LaTeX.

Each quantity is printed once, in the order it is defined, in terms of the
quantities above it (that is how the design is built and how it stays
small); nothing is expanded. What a symbol is comes from its Label
(fogen.design.vocabulary), never from parsing its name.
"""

from __future__ import annotations

import sympy as sp
from sympy.printing.latex import LatexPrinter

from fogen.design.derive import Derivation
from fogen.design.model import PlantModel
from fogen.design.modifications import MODIFICATIONS
from fogen.design.vocabulary import Label


def _heading(label: Label, m: PlantModel) -> str | None:
    if label.kind == "projection":
        return "## Projection of D_hat to [0, D_max] (docs/method.md#d-max-projection)"
    if label.kind == "eps":
        m = m.constant()      # runtime gains: the defaults (once: only the eps heading shows a gain)
        if m.boundary_layer is not None:
            return (f"## Smoothing function eps(t) (Lemma 6) with the boundary layer eps_inf = {float(m.eps_min):g} "
                    f"({m.boundary_layer}; docs/method.md#boundary-layer)")
        return "## Smoothing function eps(t) (Lemma 6)"
    if label.kind == "z":
        return f"## Step {label.index[0]}"
    return None


def modification_lines(m: PlantModel) -> list[str]:
    """One comment line per deployable modification in force (none for the paper's design)."""
    out = []
    if m.runtime_gains:
        shown = [g for g in m.gains if not g.block or g.block[1] <= g.block[2]]
        out.append("# runtime gains (inputs of the C; docs/method.md#runtime-gains), defaults: "
                   + ", ".join(f"{g.name} = {float(g.default):g}" for g in shown))
        m = m.constant()
    if m.preset != "paper":
        out.append(f"# preset {m.preset} (docs/method.md#deployable-modifications)")
    for mod in MODIFICATIONS:
        out += mod.show(m)
    return out


class _DesignLatex(LatexPrinter):
    """LaTeX as the design is written: U(.) for the unit step (U(0) = 1), as in the spec."""

    def _print_Heaviside(self, expr, exp=None):
        tex = rf"U\left({self._print(expr.args[0])}\right)"
        return tex if exp is None else rf"{tex}^{{{exp}}}"


def render_text(ctrl: Derivation) -> str:
    m = ctrl.model
    out = [f"# {m.name}: n = {m.n}, alpha = {m.alpha}, p = {list(m.p)}, q = {list(m.q)}, "
           f"{m.n_est} estimates, robust term {m.robust}, chain rule {m.chain_rule}",
           f"# g(x) = {sp.sstr(m.g)}"]
    out += [f"# phi_{i} = {sp.sstr(list(f))}" for i, f in enumerate(m.phi, start=1)]
    out += modification_lines(m)
    for sym, expr in ctrl.dag.defs.items():
        head = _heading(ctrl.dag.label(sym), m)
        if head:
            out += ["", head]
        out.append(f"{sym.name} = {sp.sstr(expr)}")
    out += ["", "## Controller outputs: u (eq:equn) and the adaptive laws (eq:eqAL_1, eq:eqALi, eq:eqALn)",
            f"u = {sp.sstr(ctrl.u)}"]
    out += [f"D^a {s.name} = {sp.sstr(law)}" for s, law in zip(m.estimates, ctrl.adaptive_law)]
    return "\n".join(out) + "\n"


def render_latex(ctrl: Derivation) -> str:
    dag = ctrl.dag
    names = {s: dag.label(s).latex for s in (*dag.defs, *dag.base)}
    latex = _DesignLatex(dict(symbol_names=names)).doprint
    lines = [r"\begin{align*}"]
    rows = [f"{names[s]} &= {latex(e)}" for s, e in dag.defs.items()]
    rows += [rf"D^{{\alpha}}{dag.label(s.symbol).latex} &= {latex(law)}"
             for s, law in zip(ctrl.model.estimates, ctrl.adaptive_law)
             if law not in dag.defs]   # the others are rows above already
    lines.append(" \\\\\n".join(rows))
    lines.append(r"\end{align*}")
    return "\n".join(lines) + "\n"

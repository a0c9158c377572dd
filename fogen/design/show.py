"""`fogen show`: the derived design, readable as text or as LaTeX.

Each quantity is printed once, in the order it is defined, in terms of the
quantities above it (that is how the design is built and how it stays
small); nothing is expanded. What a symbol is comes from its Label
(fogen.design.vocabulary), never from parsing its name.
"""

from __future__ import annotations

import sympy as sp

from fogen.design.derive import Controller
from fogen.design.vocabulary import Label


def _heading(label: Label) -> str | None:
    if label.kind == "eps":
        return "## Smoothing function eps(t) (Lemma 6)"
    if label.kind == "z":
        return f"## Step {label.index[0]}"
    return None


def render_text(ctrl: Controller) -> str:
    m = ctrl.model
    out = [f"# {m.name}: n = {m.n}, alpha = {m.alpha}, p = {list(m.p)}, q = {list(m.q)}, "
           f"{m.n_est} estimates, robust term {m.robust}, chain rule {m.chain_rule}",
           f"# g(x) = {sp.sstr(m.g)}"]
    out += [f"# phi_{i} = {sp.sstr(list(f))}" for i, f in enumerate(m.phi, start=1)]
    for sym, expr in ctrl.dag.defs.items():
        head = _heading(ctrl.dag.label(sym))
        if head:
            out += ["", head]
        out.append(f"{sym.name} = {sp.sstr(expr)}")
    out += ["", "## Controller outputs: u (eq:equn) and the adaptive laws (eq:eqAL_1, eq:eqALi, eq:eqALn)",
            f"u = {sp.sstr(ctrl.u)}"]
    out += [f"D^a {s.name} = {sp.sstr(law)}" for s, law in zip(m.estimates, ctrl.adaptive_law)]
    return "\n".join(out) + "\n"


def render_latex(ctrl: Controller) -> str:
    dag = ctrl.dag
    names = {s: dag.label(s).latex for s in (*dag.defs, *dag.base)}
    lines = [r"\begin{align*}"]
    rows = [f"{names[s]} &= {sp.latex(e, symbol_names=names)}" for s, e in dag.defs.items()]
    rows += [rf"D^{{\alpha}}{dag.label(s.symbol).latex} &= {sp.latex(law, symbol_names=names)}"
             for s, law in zip(ctrl.model.estimates, ctrl.adaptive_law)
             if law not in dag.defs]   # the others are rows above already
    lines.append(" \\\\\n".join(rows))
    lines.append(r"\end{align*}")
    return "\n".join(lines) + "\n"

"""`fogen show`: the derived design, readable as text or as LaTeX.

Each quantity is printed once, in the order it is defined, in terms of the
quantities above it (that is how the design is built and how it stays
small); nothing is expanded.
"""

from __future__ import annotations

import re

import sympy as sp

from fogen.design.derive import Controller

def _latex_name(name: str) -> str:
    """LaTeX for a base or intermediate symbol name."""
    if "__d" in name:   # d<q>__d<v>: a derivative intermediate (dag.py), nested per order
        parts = name.split("__d")
        order = len(parts) - 1
        inner = _latex_name(parts[0][order:])
        wrt = " ".join(r"\partial " + _latex_name(v) for v in parts[1:])
        sup = "" if order == 1 else f"^{{{order}}}"
        return rf"\frac{{\partial{sup} {inner}}}{{{wrt}}}"
    rules = [
        (r"theta_v(\d+)_(\d+)", r"\hat{\theta}_{v,#1,#2}"),
        (r"theta(\d+)_(\d+)", r"\theta_{#1,#2}"),
        (r"law_theta_v(\d+)_(\d+)", r"D^{\alpha}\hat{\theta}_{v,#1,#2}"),
        (r"law_rho(\d+)", r"D^{\alpha}\hat{\rho}_{#1}"),
        (r"law_D", r"D^{\alpha}\hat{D}"),
        (r"phiv(\d+)_(\d+)", r"\phi_{v,#1,#2}"),
        (r"rho(\d+)", r"\hat{\rho}_{#1}"),
        (r"alpha(\d+)", r"\alpha_{#1}"),
        (r"zeta(\d+)", r"\zeta_{#1}"),
        (r"z(\d+)", r"z_{#1}"),
        (r"x(\d+)", r"x_{#1}"),
        (r"D", r"\hat{D}"),
        (r"dr", r"D^{\alpha} r"),
        (r"eps", r"\epsilon"),
        (r"s_robust", r"s"),
        (r"u_ctrl", r"u"),
    ]
    for pat, rep in rules:
        m = re.fullmatch(pat, name)
        if m:
            for k, grp in enumerate(m.groups(), start=1):
                rep = rep.replace(f"#{k}", grp)
            return rep
    return name


def _heading(name: str) -> str | None:
    if name == "eps":
        return "## Smoothing function eps(t) (Lemma 6)"
    m = re.fullmatch(r"z(\d+)", name)
    if m:
        return f"## Step {m.group(1)}"
    return None


def render_text(ctrl: Controller) -> str:
    m = ctrl.model
    out = [f"# {m.name}: n = {m.n}, alpha = {m.alpha}, p = {list(m.p)}, q = {list(m.q)}, "
           f"{m.n_est} estimates, robust term {m.robust}, chain rule {m.chain_rule}",
           f"# g(x) = {sp.sstr(m.g)}"]
    out += [f"# phi_{i} = {sp.sstr(list(f))}" for i, f in enumerate(m.phi, start=1)]
    for sym, expr in ctrl.dag.defs.items():
        head = _heading(sym.name)
        if head:
            out += ["", head]
        out.append(f"{sym.name} = {sp.sstr(expr)}")
    out += ["", "## Controller outputs: u (eq:equn) and the adaptive laws (eq:eqAL_1, eq:eqALi, eq:eqALn)",
            f"u = {sp.sstr(ctrl.u)}"]
    out += [f"D^a {s.name} = {sp.sstr(law)}" for s, law in zip(m.estimates, ctrl.adaptive_law)]
    return "\n".join(out) + "\n"


def render_latex(ctrl: Controller) -> str:
    names = {s: _latex_name(s.name) for s in ctrl.dag.defs}
    for s in ctrl.dag.base:
        names[s] = _latex_name(s.name)
    lines = [r"\begin{align*}"]
    rows = [f"{names[s]} &= {sp.latex(e, symbol_names=names)}" for s, e in ctrl.dag.defs.items()]
    rows += [rf"D^{{\alpha}}{_latex_name(s.name)} &= {sp.latex(law, symbol_names=names)}"
             for s, law in zip(ctrl.model.estimates, ctrl.adaptive_law)
             if law not in ctrl.dag.defs]   # the others are rows above already
    lines.append(" \\\\\n".join(rows))
    lines.append(r"\end{align*}")
    return "\n".join(lines) + "\n"

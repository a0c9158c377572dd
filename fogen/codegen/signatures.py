"""C signatures of every public emitted function, declared once.

The header's prototypes are rendered from these objects and the manifest
(`<name>.json`) records them, so the C, the manifest and every binding
(fogen.codegen.binding: ctypes) agree by construction. A parameter's
`kind` is one of

    real     the build's scalar type <name>_real
    int      C int          long   C long         ulong  unsigned long
    ctrl     <name>_ctrl    sim    <name>_sim     (struct types: passed by pointer)

An array parameter has `size` (a size macro such as "NX", or a number);
a scalar output (`direction == "out"`, no size) is passed by pointer.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from fogen.codegen.ir import GraphFunction

_MACRO = re.compile(r"\b[A-Z][A-Z0-9_]*\b")


def size_expression(size: str | int, prefix: str) -> str:
    """A size in C: "NX" -> PREFIX_NX, "1 + NX + NEST" -> 1 + PREFIX_NX + PREFIX_NEST."""
    if isinstance(size, int):
        return str(size)
    return _MACRO.sub(lambda m: f"{prefix.upper()}_{m.group(0)}", size)


def size_value(size: str | int, sizes: dict[str, int]) -> int:
    """The same size as a number, from the build's size macros."""
    if isinstance(size, int):
        return size
    total = 0
    for term in size.split("+"):
        term = term.strip()
        total += int(term) if term.isdigit() else sizes[term]
    return total

KINDS = ("real", "int", "long", "ulong", "ctrl", "sim")
RETURNS = ("void", "int", "long", "ulong", "real")


@dataclass(frozen=True)
class CParam:
    name: str
    kind: str                       # one of KINDS
    direction: str = "in"           # in | out | inout
    size: str | int | None = None   # array length: size macros ("NX", "1 + NX + NEST"), a number, "*"
                                    # (unbounded: a plain pointer); None: scalar
    doc: str = ""

    def c(self, prefix: str, real: str) -> str:
        if self.kind in ("ctrl", "sim"):
            const = "const " if self.direction == "in" else ""
            return f"{const}{prefix}_{self.kind} *{self.name}"
        ctype = {"real": real, "int": "int", "long": "long", "ulong": "unsigned long"}[self.kind]
        if self.size is None:
            return f"{ctype} *{self.name}" if self.direction != "in" else f"{ctype} {self.name}"
        const = "const " if self.direction == "in" else ""
        if self.size == "*":
            return f"{const}{ctype} *{self.name}"
        return f"{const}{ctype} {self.name}[{size_expression(self.size, prefix)}]"


@dataclass(frozen=True)
class CSignature:
    name: str                       # without the prefix
    returns: str                    # one of RETURNS
    params: tuple[CParam, ...]
    doc: str = ""
    group: str = "expression"       # expression | controller | simulation (NO_SIM leaves it out)

    def c(self, prefix: str, real: str) -> str:
        ret = {"void": "void", "int": "int", "long": "long", "ulong": "unsigned long", "real": real}[self.returns]
        params = ", ".join(p.c(prefix, real) for p in self.params) or "void"
        return f"{ret} {prefix}_{self.name}({params})"


def expression_signature(f: GraphFunction) -> CSignature:
    """The signature of an emitted expression function (ports, then the work array)."""
    params = [CParam(p.name, "real", "in", None if p.scalar else p.size, p.doc) for p in f.inputs]
    params += [CParam(p.name, "real", "out", None if p.scalar else p.size, p.doc) for p in f.outputs]
    params.append(CParam("work", "real", "inout", "WORK_SIZE", "scratch owned by the caller"))
    return CSignature(f.name, "void", tuple(params), f.doc, "expression")


def wrapper_signatures() -> tuple[CSignature, ...]:
    """<name>_control and <name>_adaptive_law: control_law with one output dropped."""
    ins = (CParam("t", "real"), CParam("x", "real", size="NX"), CParam("r", "real"), CParam("dr", "real"),
           CParam("est", "real", size="NEST"))
    work = CParam("work", "real", "inout", "WORK_SIZE", "scratch owned by the caller")
    return (
        CSignature("control", "void", (*ins, CParam("u", "real", "out", doc="control input u"), work),
                   "u alone: control_law without the laws (same cost)."),
        CSignature("adaptive_law", "void", (*ins, CParam("dest", "real", "out", "NEST", "D^alpha est"), work),
                   "D^alpha est alone: control_law without u (same cost)."),
    )


def controller_signatures() -> tuple[CSignature, ...]:
    """The firmware API: the controller object and its step."""
    c = CParam("c", "ctrl", "inout", doc="the controller (caller-owned)")
    return (
        CSignature("ctrl_size", "ulong", (), "sizeof(<name>_ctrl), for callers that allocate it from another language.",
                   "controller"),
        CSignature("init", "int", (c, CParam("h", "real", doc="sampling period; must equal <NAME>_H"),
                                   CParam("est0", "real", size="NEST", doc="initial estimates (layout EST_*)")),
                   "Prepare c for a run (also: reset). Returns OK, ERR_STEP or ERR_INPUT.", "controller"),
        CSignature("step", "int", (c, CParam("t", "real", doc="time since init [s]"),
                                   CParam("x", "real", size="NX", doc="measured state"),
                                   CParam("r", "real", doc="reference r(t)"),
                                   CParam("dr", "real", doc="D^alpha r(t)"),
                                   CParam("u", "real", "out", doc="control to apply until the next sample")),
                   "One sample: correct, compute u, predict. Returns OK or an error code.", "controller"),
    )


def simulation_signatures() -> tuple[CSignature, ...]:
    """The joint closed-loop simulation driver (left out of firmware with <NAME>_NO_SIM)."""
    s = CParam("s", "sim", "inout", doc="the simulation (caller-owned)")
    s_in = CParam("s", "sim", "in", doc="the simulation")
    return (
        CSignature("sim_size", "ulong", (), "sizeof(<name>_sim).", "simulation"),
        CSignature("sim_init", "int", (s, CParam("x0", "real", size="NX"), CParam("est0", "real", size="NEST"),
                                       CParam("theta", "real", size="NTHETA"), CParam("r0", "real"),
                                       CParam("dr0", "real"), CParam("d0", "real"), CParam("controlled", "int")),
                   "r0, dr0, d0: r, D^alpha r and d at t = 0. Graded start-up substeps are used.", "simulation"),
        CSignature("sim_next_time", "real", (s_in,), "Time of the next node.", "simulation"),
        CSignature("sim_step", "int", (s, CParam("r", "real"), CParam("dr", "real"), CParam("d", "real")),
                   "Advance to the next node; r, dr, d are the inputs at that node's time.", "simulation"),
        CSignature("sim_run", "long", (s, CParam("n", "long"), CParam("inputs", "real", size="*"),
                                       CParam("log", "real", "out", size="*"), CParam("bound", "real")),
                   "Up to n nodes: inputs[3k..3k+2] = r, dr, d; log receives sim_read after each.", "simulation"),
        CSignature("sim_read", "void", (s_in, CParam("out", "real", "out", size="1 + NX + NEST")),
                   "out = [u, x, est] at the last node.", "simulation"),
    )


#: Status codes of <name>_init and <name>_step: name -> (value, meaning).
STATUS = {
    "OK": (0, "sample taken"),
    "ERR_INPUT": (1, "t, x, r or dr not finite: u = last u, estimates unchanged"),
    "ERR_GAIN": (2, "|g(x)| < G_MIN: u = last u, estimates unchanged"),
    "ERR_NONFINITE": (3, "u or an estimate came out non-finite: u = last u, estimates unchanged"),
    "ERR_STEP": (4, "init: h is not the sampling period the tables are built for"),
}

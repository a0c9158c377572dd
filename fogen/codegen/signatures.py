"""C signatures of every public emitted function, declared once.

The header's prototypes and the source's definition heads are rendered from
these objects and the manifest (`<name>.json`) records them, so the C, the
manifest and every binding (fogen.codegen.binding: ctypes) agree by
construction. A parameter's `kind` is one of

    real     the build's scalar type <name>_real
    i32      int32_t        u32    uint32_t
    ctrl     <name>_ctrl    sim    <name>_sim    smp    <name>_smp   (structs: passed by pointer)
    ref      <name>_ref     (the on-target differentiator of the reference)
    gains    <name>_gains   (runtime-gain builds: the gain vector, layout <NAME>_GAIN_*)

and a return type one of void, i32, u32, real, status (<name>_status, the
enum of STATUS). An array parameter has `size` (a size macro such as "NX",
or a number); a scalar output (`direction == "out"`, no size) is passed by
pointer.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fogen.codegen.ir import GraphFunction

_MACRO = re.compile(r"\b[A-Z][A-Z0-9_]*\b")

#: Line width of the rendered prototypes and definition heads.
WIDTH = 100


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


KINDS = ("real", "i32", "u32", "ctrl", "sim", "smp", "ref", "gains")
STRUCTS = ("ctrl", "sim", "smp", "ref", "gains")
RETURNS = ("void", "i32", "u32", "real", "status")
_CTYPES = {"i32": "int32_t", "u32": "uint32_t"}


def wrap(head: str, params: list[str], width: int = WIDTH, indent: str = "    ") -> str:
    """`head(p1, p2, ...)` broken after commas so no line exceeds `width` (when a
    parameter fits); continuation lines are indented by `indent`."""
    one = f"{head}({', '.join(params) or 'void'})"
    if len(one) <= width or not params:
        return one
    lines, line = [], f"{head}("
    for k, p in enumerate(params):
        piece = p + (", " if k + 1 < len(params) else ")")
        if len(line) + len(piece.rstrip()) > width and line.strip() not in ("", f"{head}("):
            lines.append(line.rstrip())
            line = indent
        line += piece
    lines.append(line)
    return "\n".join(lines)


@dataclass(frozen=True)
class CParam:
    name: str
    kind: str                       # one of KINDS
    direction: str = "in"           # in | out | inout
    size: str | int | None = None   # array length: size macros ("NX", "1 + NX + NEST"), a number, "*"
                                    # (unbounded: a plain pointer); None: scalar
    doc: str = ""

    def c(self, prefix: str, real: str) -> str:
        if self.kind in STRUCTS:
            const = "const " if self.direction == "in" else ""
            return f"{const}{prefix}_{self.kind} *{self.name}"
        ctype = real if self.kind == "real" else _CTYPES[self.kind]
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

    def return_type(self, prefix: str, real: str) -> str:
        return {"void": "void", "i32": "int32_t", "u32": "uint32_t", "real": real,
                "status": f"{prefix}_status"}[self.returns]

    def c(self, prefix: str, real: str) -> str:
        """The prototype on one line (without the semicolon)."""
        params = ", ".join(p.c(prefix, real) for p in self.params) or "void"
        return f"{self.return_type(prefix, real)} {prefix}_{self.name}({params})"

    def wrapped(self, prefix: str, real: str, width: int = WIDTH) -> str:
        """The same, broken at `width` columns."""
        return wrap(f"{self.return_type(prefix, real)} {prefix}_{self.name}",
                    [p.c(prefix, real) for p in self.params], width)


def expression_signature(f: GraphFunction) -> CSignature:
    """The signature of an emitted expression function (ports, then the work array)."""
    params = [CParam(p.name, "real", "in", None if p.scalar else p.size, p.doc) for p in f.inputs]
    params += [CParam(p.name, "real", "out", None if p.scalar else p.size, p.doc) for p in f.outputs]
    params.append(CParam("work", "real", "inout", "WORK_SIZE", "scratch owned by the caller"))
    return CSignature(f.name, "void", tuple(params), f.doc, "expression")


def wrapper_signatures(gains: bool = False) -> tuple[CSignature, ...]:
    """<name>_control and <name>_adaptive_law: control_law with one output dropped
    (gains: the runtime-gain build's gain vector follows est)."""
    ins = (CParam("t", "real"), CParam("x", "real", size="NX"), CParam("r", "real"), CParam("dr", "real"),
           CParam("est", "real", size="NEST"),
           *((CParam("gains", "real", size="NGAINS", doc="the gains, layout GAIN_*"),) if gains else ()))
    work = CParam("work", "real", "inout", "WORK_SIZE", "scratch owned by the caller")
    return (
        CSignature("control", "void", (*ins, CParam("u", "real", "out", doc="control input u"), work),
                   "u alone: control_law without the laws (same cost)."),
        CSignature("adaptive_law", "void", (*ins, CParam("dest", "real", "out", "NEST", "D^alpha est"), work),
                   "D^alpha est alone: control_law without u (same cost)."),
    )


def gain_signatures() -> tuple[CSignature, ...]:
    """Runtime-gain builds (docs/method.md#runtime-gains): the gains of a controller, set at run time."""
    c = CParam("c", "ctrl", "inout", doc="the controller (caller-owned)")
    c_in = CParam("c", "ctrl", "in", doc="the controller")
    return (
        CSignature("gains_default", "void", (CParam("g", "gains", "out", doc="receives the default gains"),),
                   "The gains of the spec the build was generated from (what init loads).", "controller"),
        CSignature("check_gains", "status", (CParam("g", "gains", "in", doc="gains to check"),),
                   "OK when every gain is finite, c, lambda, eta, a (eps_inf, D_max, sigma) are > 0 and every "
                   "Gamma_i is symmetric positive definite (Cholesky); else ERR_GAINS.", "controller"),
        CSignature("set_gains", "status", (c, CParam("g", "gains", "in", doc="the new gains")),
                   "Use g from the next sample on, if check_gains accepts it: OK; else ERR_GAINS and the "
                   "old gains are kept. The sampled-data rule is not re-checked.", "controller"),
        CSignature("get_gains", "void", (c_in, CParam("g", "gains", "out", doc="receives the gains in use")),
                   "The gains in use.", "controller"),
    )


def controller_signatures(gains: bool = False) -> tuple[CSignature, ...]:
    """The firmware API: the controller object, its step and its accessors (gains: and the
    runtime-gain functions)."""
    c = CParam("c", "ctrl", "inout", doc="the controller (caller-owned)")
    c_in = CParam("c", "ctrl", "in", doc="the controller")
    return (*_controller_core(c, c_in), *(gain_signatures() if gains else ()))


def _controller_core(c: CParam, c_in: CParam) -> tuple[CSignature, ...]:
    return (
        CSignature("init", "status", (c, CParam("h", "real", doc="sampling period; must equal <NAME>_H"),
                                      CParam("est0", "real", size="NEST", doc="initial estimates (layout EST_*)")),
                   "Prepare c for a run (also: reset). Returns OK, ERR_STEP or ERR_INPUT.", "controller"),
        CSignature("step", "status", (c, CParam("t", "real", doc="time since init [s]"),
                                      CParam("x", "real", size="NX", doc="measured state"),
                                      CParam("r", "real", doc="reference r(t)"),
                                      CParam("dr", "real", doc="D^alpha r(t)"),
                                      CParam("u", "real", "out", doc="control to apply until the next sample")),
                   "One sample: correct, compute u, predict. Returns OK (or BEYOND_HORIZON: taken, past "
                   "the validated horizon) or an error code (sample not taken).", "controller"),
        CSignature("last_u", "real", (c_in,), "The last control returned (0 before the first sample).",
                   "controller"),
        CSignature("estimates", "void", (c_in, CParam("est", "real", "out", "NEST", "layout EST_*")),
                   "The estimates at the last accepted sample.", "controller"),
        CSignature("last_status", "status", (c_in,), "The status of the last init or step.", "controller"),
        CSignature("ctrl_size", "u32", (), "sizeof(<name>_ctrl), for callers that allocate it from another "
                   "language.", "controller"),
    )


def reference_signatures() -> tuple[CSignature, ...]:
    """D^alpha r on the target (<name>_ref_*): the fixed-memory Caputo differentiator of
    the sampled reference, part of firmware builds (group controller)."""
    ref = CParam("ref", "ref", "inout", doc="the differentiator (caller-owned)")
    return (
        CSignature("ref_init", "void", (ref, CParam("r0", "real", doc="r(0), the reference at sample 0")),
                   "Prepare ref for a run (also: reset) at sample 0; D^alpha r(0) = 0.", "controller"),
        CSignature("ref_step", "real", (ref, CParam("r", "real", doc="r(k H), the reference at sample k >= 1")),
                   "D^alpha r(k H) from the samples so far (a non-finite r: returned, ref unchanged).",
                   "controller"),
        CSignature("ref_beyond_horizon", "i32", (CParam("ref", "ref", "in", doc="the differentiator"),),
                   "1 once the last sample lies past the validated horizon, else 0.", "controller"),
        CSignature("ref_size", "u32", (), "sizeof(<name>_ref), for callers that allocate it from another "
                   "language.", "controller"),
    )


#: The sampled drivers' measurement noise (docs/method.md#measurement-noise): drawn by the caller.
_NOISE = CParam("noise", "real", size="*", doc="noise[NX k + i] is added to x_i as the step of the sample ending "
                "interval k sees it (never to the plant); NULL: no noise")


def reference_simulation_signatures() -> tuple[CSignature, ...]:
    """The sampled simulation with D^alpha r from <name>_ref_step (left out by <NAME>_NO_SIM)."""
    return (
        CSignature("smp_run_ref", "i32", (
            CParam("s", "smp", "inout", doc="the sampled simulation (caller-owned)"),
            CParam("ref", "ref", "inout", doc="the reference's differentiator (ref_init(ref, r0) first)"),
            CParam("n", "i32", doc="how many"),
            CParam("rdr", "real", "inout", size="*", doc="rdr[2k] = r at the end of interval k (in); "
                   "rdr[2k+1] receives ref_step(ref, rdr[2k]) (out)"),
            CParam("dist", "real", size="*"), _NOISE, CParam("log", "real", "out", size="*"),
            CParam("bound", "real")),
            "smp_run with dr = ref_step(ref, r) at each sample instead of an input. Returns the plant "
            "nodes done.", "simulation"),
    )


def simulation_signatures(gains: bool = False) -> tuple[CSignature, ...]:
    """The closed-loop simulation drivers (left out of firmware with <NAME>_NO_SIM):
    joint (<name>_sim_*) and sampled (<name>_smp_*); gains: their init takes the gains."""
    s = CParam("s", "sim", "inout", doc="the simulation (caller-owned)")
    s_in = CParam("s", "sim", "in", doc="the simulation")
    p = CParam("s", "smp", "inout", doc="the sampled simulation (caller-owned)")
    p_in = CParam("s", "smp", "in", doc="the sampled simulation")
    n = CParam("n", "i32", doc="how many")
    start = (CParam("x0", "real", size="NX"), CParam("est0", "real", size="NEST"),
             CParam("theta", "real", size="NTHETA"), CParam("r0", "real"), CParam("dr0", "real"),
             CParam("d0", "real"), CParam("controlled", "i32", doc="0: u = 0, the estimates stay put"),
             *((CParam("gains", "gains", "in", doc="the controller's gains (checked as set_gains checks them)"),)
               if gains else ()))
    return (
        CSignature("sim_size", "u32", (), "sizeof(<name>_sim).", "simulation"),
        CSignature("sim_init", "status", (s, *start),
                   "r0, dr0, d0: r, D^alpha r and d at t = 0. Graded start-up substeps are used.", "simulation"),
        CSignature("sim_times", "void", (n, CParam("t", "real", "out", size="*")),
                   "t[k] = time of node k (t[0] = 0): the joint driver's nodes.", "simulation"),
        CSignature("sim_next_time", "real", (s_in,), "Time of the next node.", "simulation"),
        CSignature("sim_step", "status", (s, CParam("r", "real"), CParam("dr", "real"), CParam("d", "real")),
                   "Advance to the next node; r, dr, d are the inputs at that node's time.", "simulation"),
        CSignature("sim_run", "i32", (s, n, CParam("inputs", "real", size="*"),
                                      CParam("log", "real", "out", size="*"), CParam("bound", "real")),
                   "Up to n nodes: inputs[3k..3k+2] = r, dr, d; log receives sim_read after each.", "simulation"),
        CSignature("sim_read", "void", (s_in, CParam("out", "real", "out", size="SIM_LOG")),
                   "out = [u, x, est] at the last node.", "simulation"),
        CSignature("smp_size", "u32", (), "sizeof(<name>_smp).", "simulation"),
        CSignature("smp_init", "status", (p, *start[:7],
                                          CParam("noise0", "real", size="*", doc="NX values added to x0 as the "
                                                 "step of sample 0 sees it; NULL: no noise"),
                                          CParam("quantum", "real", doc="the measurement quantiser's step (0: "
                                                 "none), applied after the noise"), *start[7:]),
                   "Sample 0: <name>_step at t = 0 on x0 (as measured), u held from there.", "simulation"),
        CSignature("smp_times", "void", (n, CParam("t", "real", "out", size="*")),
                   "t[k] = time of plant node k (t[0] = 0, k H / SUBSTEPS).", "simulation"),
        CSignature("smp_run", "i32", (p, n, CParam("ref", "real", size="*"), CParam("dist", "real", size="*"),
                                      _NOISE, CParam("log", "real", "out", size="*"), CParam("bound", "real")),
                   "n samples: ref[2k..2k+1] = r, dr at the end of interval k; dist[SUBSTEPS k + j] = d at "
                   "its plant node j + 1; the step of that sample sees x + noise[NX k ..] (quantised); log "
                   "receives smp_read after each plant node. Returns the plant nodes done.", "simulation"),
        CSignature("smp_read", "void", (p_in, CParam("out", "real", "out", size="SMP_LOG")),
                   "out = [t, u, x, est, status] at the last plant node.", "simulation"),
    )


#: Status codes of <name>_init and <name>_step: name -> (value, meaning).
STATUS = {
    "OK": (0, "sample taken"),
    "ERR_INPUT": (1, "t, x, r or dr not finite: u = last u, estimates unchanged"),
    "ERR_GAIN": (2, "|g(x)| < G_MIN: u = last u, estimates unchanged"),
    "ERR_NONFINITE": (3, "u or an estimate came out non-finite: u = last u, estimates unchanged"),
    "ERR_STEP": (4, "init: h is not the sampling period the tables are built for"),
    "BEYOND_HORIZON": (5, "sample taken, but past the validated horizon (the adaptive laws' memory "
                          "is approximated beyond tol)"),
}

#: The statuses of <name>_step that take the sample; every other one (ERR_*) refuses it (u held,
#: estimates unchanged) and is an error of the run it happens in (simulate, sweep, the API's
#: Controller.step and Result.status). BEYOND_HORIZON is taken: a note, not an error.
TAKEN = ("OK", "BEYOND_HORIZON", "OUT_OF_REGION")


def refused(status: str) -> bool:
    """True for a status name of <name>_step that refuses the sample (ERR_*, or a code unknown to
    the manifest); False for OK, BEYOND_HORIZON and OUT_OF_REGION (notes: the sample is taken)."""
    return status not in TAKEN


#: The status code runtime-gain builds add (docs/method.md#runtime-gains).
GAIN_STATUS = {
    "ERR_GAINS": (6, "set_gains: a gain is not finite or not positive, or a Gamma_i is not symmetric positive "
                     "definite: the old gains are kept"),
}


#: The status code the region guard adds (docs/method.md#region-guard).
GUARD_STATUS = {
    "OUT_OF_REGION": (7, "sample taken outside the operating region (x or r beyond the region's box): u is "
                         "computed and returned, the estimates are frozen for this sample"),
}


def status_codes(gains: bool = False, guard: bool = False) -> dict[str, tuple[int, str]]:
    """The status codes of a build: STATUS, GAIN_STATUS with runtime gains, GUARD_STATUS with the
    region guard."""
    return {**STATUS, **(GAIN_STATUS if gains else {}), **(GUARD_STATUS if guard else {})}


def wrap_c(text: str, width: int = WIDTH) -> str:
    """Break the lines of generated C longer than `width`: a trailing comment moves
    onto its own line above the code, a comment is re-wrapped at word boundaries, a
    statement or declaration breaks after a comma (else before || / &&) inside
    parentheses with the continuation indented by 4. Preprocessor directives are only
    relieved of their trailing comments. The generated C has no string literals
    outside #include, so no break lands inside one."""
    out: list[str] = []
    for line in text.split("\n"):
        out.extend(_wrap_line(line, width))
    return "\n".join(out)


_TRAILING = re.compile(r"^(?P<code>.*?\S)\s+(?P<comment>/\*(?:(?!\*/).)*\*/)\s*$")


def _wrap_line(line: str, width: int) -> list[str]:
    if len(line) <= width:
        return [line]
    indent = line[:len(line) - len(line.lstrip())]
    body = line.strip()
    if body.startswith(("/*", "*")):
        return _wrap_comment(line, width)
    m = _TRAILING.match(line)
    if m and not m.group("code").strip().startswith(("/*", "*")):
        code = m.group("code")
        return _wrap_comment(indent + m.group("comment"), width) + _wrap_line(code, width)
    if body.startswith("#"):
        return [line]
    return _wrap_code(line, width, indent)


def _wrap_comment(line: str, width: int) -> list[str]:
    indent = line[:len(line) - len(line.lstrip())]
    body = line.strip()
    if body.startswith("/*") and body.endswith("*/"):            # one complete comment
        text, first, cont, close = body[2:-2], indent + "/*", indent + " *", " */"
    elif body.startswith("/*"):                                  # the first line of a block
        text, first, cont, close = body[2:], indent + "/*", indent + " *", ""
    else:                                                        # inside a block: " * text" (maybe "*/")
        ends = body.endswith("*/")
        text = body[1:-2] if ends else body[1:]
        first = cont = indent + "*"
        close = " */" if ends else ""
    words = text.split()
    if not words:
        return [line]
    lead = text[:len(text) - len(text.lstrip())] or " "           # keep the indentation of the text
    first, cont = first + lead[:-1], cont + lead[:-1]
    lines, cur = [], first
    for k, w in enumerate(words):
        tail = len(close) if k == len(words) - 1 else 0            # the last word carries the " */"
        if len(cur) + 1 + len(w) + tail > width and cur not in (first, cont):
            lines.append(cur)
            cur = cont + "  " if cont.endswith("*" + lead[:-1]) and len(lead) > 1 else cont
        cur += " " + w
    lines.append(cur + close)
    return lines


def _break_points(line: str, start: int) -> list[int]:
    """Indices at which a code line may break, best first: after ', ' or after an
    opening '(' (the generated C has no comma operator), else before ' || ' / ' && ',
    else before ' + ' / ' * ' inside parentheses."""
    depth, commas, logic, arith = 0, [], [], []
    for k in range(start, len(line)):
        ch = line[k]
        if ch in "([":
            depth += 1
            if ch == "(" and k + 1 < len(line) and line[k + 1] != ")":
                commas.append(k + 1)
        elif ch in ")]":
            depth -= 1
        elif line.startswith(", ", k):
            commas.append(k + 1)
        elif line.startswith(" || ", k) or line.startswith(" && ", k):
            logic.append(k)
        elif depth >= 1 and (line.startswith(" + ", k) or line.startswith(" * ", k)):
            arith.append(k)
    return commas or logic or arith


def _wrap_code(line: str, width: int, indent: str) -> list[str]:
    lines = []
    cont = indent + "    "
    while len(line) > width:
        points = [p for p in _break_points(line, len(indent)) if len(cont) < p <= width]
        if not points:
            break
        p = points[-1]
        lines.append(line[:p].rstrip())
        line = cont + line[p:].lstrip()
    lines.append(line)
    return lines

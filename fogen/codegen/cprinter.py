"""C printer for CasADi instruction lists, in a chosen scalar precision.

Every floating literal and libm call goes through `CPrinter`, so the float
build has `f`-suffixed literals and `sinf`/`sqrtf`/... and no double
promotion, and the double build prints literals that round-trip exactly.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import casadi as ca

from fogen.core.errors import FogenError
from fogen.core.functions import libm_by_opcode
from fogen.core.precision import Precision

from fogen.codegen.ir import GraphFunction, Port

_BINARY = {
    ca.OP_ADD: "{0} + {1}", ca.OP_SUB: "{0} - {1}", ca.OP_MUL: "{0} * {1}", ca.OP_DIV: "{0} / {1}",
}
_LIBM = libm_by_opcode()       # opcode -> (libm name in double, arity): fogen.core.functions


PART_SIZE = 400


@dataclass(frozen=True)
class CodePart:
    statements: tuple[str, ...]
    inputs: tuple[int, ...]     # indices of the input ports the part reads
    outputs: tuple[int, ...]    # indices of the output ports it writes


class CPrinter:
    def __init__(self, precision: str, real: str):
        if precision not in ("double", "float"):
            raise ValueError(precision)
        self.precision = precision
        self.real = real

    def literal(self, x: float) -> str:
        """A C literal of the scalar type; exact round trip in its precision."""
        if not math.isfinite(x):
            raise FogenError(f"a constant of the design is not finite ({x!r}): it cannot be printed in C")
        if self.precision == "float":
            x32 = struct.unpack("f", struct.pack("f", x))[0]
            if not math.isfinite(x32):   # struct packs an out-of-range value as inf
                raise FogenError(f"the constant {x:.6g} of the design is beyond the range of float precision "
                                 f"(|value| <= {Precision.FLOAT.max_finite:.4g}): build in double")
            text = f"{x32:.9g}"
            suffix = "f"
        else:
            text = repr(float(x))
            suffix = ""
        if not any(ch in text for ch in ".en"):
            text += ".0"
        return text + suffix

    def libm(self, name: str) -> str:
        return name + "f" if self.precision == "float" else name

    def parameter(self, p: Port, output: bool) -> str:
        if p.scalar and not output:
            return f"{self.real} {p.name}"
        qual = "" if output else "const "
        return f"{qual}{self.real} {p.name}[{max(p.size, 1)}]"

    def statement(self, fn: GraphFunction, ins) -> tuple[str, int | None, int | None]:
        """One C statement for one instruction, with the input / output port it touches."""
        op, i, o = ins.op, ins.inputs, ins.outputs
        one, zero = self.literal(1.0), self.literal(0.0)
        w = "work[{}]".format
        if op == ca.OP_INPUT:
            port = fn.inputs[i[0]]
            src = port.name if port.scalar else f"{port.name}[{i[1]}]"
            return f"{w(o[0])} = {src};", i[0], None
        if op == ca.OP_OUTPUT:
            return f"{fn.outputs[o[0]].name}[{o[1]}] = {w(i[0])};", None, o[0]
        if op == ca.OP_CONST:
            rhs = self.literal(ins.constant)
        elif op in _BINARY:
            rhs = _BINARY[op].format(w(i[0]), w(i[1]))
        elif op in _LIBM:
            name, arity = _LIBM[op]
            rhs = f"{self.libm(name)}({', '.join(w(k) for k in i[:arity])})"
        elif op == ca.OP_NEG:
            rhs = f"-{w(i[0])}"
        elif op == ca.OP_SQ:
            rhs = f"{w(i[0])} * {w(i[0])}"
        elif op == ca.OP_TWICE:
            rhs = f"{w(i[0])} + {w(i[0])}"
        elif op == ca.OP_INV:
            rhs = f"{one} / {w(i[0])}"
        elif op == ca.OP_ASSIGN:
            rhs = w(i[0])
        elif op == ca.OP_SIGN:
            a = w(i[0])
            rhs = f"({a} > {zero}) ? {one} : (({a} < {zero}) ? -{one} : {zero})"
        elif op in (ca.OP_LE, ca.OP_LT):
            rel = "<=" if op == ca.OP_LE else "<"
            rhs = f"({w(i[0])} {rel} {w(i[1])}) ? {one} : {zero}"
        elif op == ca.OP_IF_ELSE_ZERO:
            rhs = f"({w(i[0])} != {zero}) ? {w(i[1])} : {zero}"
        else:
            raise NotImplementedError(f"CasADi operation {op} has no C printer")
        return f"{w(o[0])} = {rhs};", None, None

    def parts(self, fn: GraphFunction, max_statements: int = PART_SIZE) -> list[CodePart]:
        """The body cut into parts of at most `max_statements` statements.

        Values flow between parts through the caller's work array, so any cut
        is valid. gcc's optimisation time grows faster than linearly with the
        length of one function; parts keep large designs (n = 7) quick to build."""
        out: list[CodePart] = []
        lines: list[str] = []
        ins_used: set[int] = set()
        outs_used: set[int] = set()
        for ins in fn.instructions:
            text, pin, pout = self.statement(fn, ins)
            lines.append(text)
            if pin is not None:
                ins_used.add(pin)
            if pout is not None:
                outs_used.add(pout)
            if len(lines) == max_statements:
                out.append(CodePart(tuple(lines), tuple(sorted(ins_used)), tuple(sorted(outs_used))))
                lines, ins_used, outs_used = [], set(), set()
        if lines or not out:
            out.append(CodePart(tuple(lines), tuple(sorted(ins_used)), tuple(sorted(outs_used))))
        return out

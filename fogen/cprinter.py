"""C printer for CasADi instruction lists, in a chosen scalar precision.

Every floating literal and libm call goes through `CPrinter`, so the float
build has `f`-suffixed literals and `sinf`/`sqrtf`/... and no double
promotion, and the double build prints literals that round-trip exactly.
"""

from __future__ import annotations

import math
import struct

import casadi as ca

from .casadi_graph import GraphFunction, Port

_BINARY = {
    ca.OP_ADD: "{0} + {1}", ca.OP_SUB: "{0} - {1}", ca.OP_MUL: "{0} * {1}", ca.OP_DIV: "{0} / {1}",
}
_LIBM1 = {
    ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan", ca.OP_EXP: "exp", ca.OP_LOG: "log",
    ca.OP_SQRT: "sqrt", ca.OP_SINH: "sinh", ca.OP_COSH: "cosh", ca.OP_TANH: "tanh",
    ca.OP_ATAN: "atan", ca.OP_FABS: "fabs",
}
_LIBM2 = {ca.OP_POW: "pow", ca.OP_CONSTPOW: "pow", ca.OP_FMAX: "fmax", ca.OP_FMIN: "fmin",
          ca.OP_HYPOT: "hypot"}


class CPrinter:
    def __init__(self, precision: str, real: str):
        if precision not in ("double", "float"):
            raise ValueError(precision)
        self.precision = precision
        self.real = real

    def literal(self, x: float) -> str:
        """A C literal of the scalar type; exact round trip in its precision."""
        if not math.isfinite(x):
            raise ValueError(f"non-finite constant {x!r} in generated code")
        if self.precision == "float":
            x32 = struct.unpack("f", struct.pack("f", x))[0]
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

    def body(self, fn: GraphFunction) -> list[str]:
        """Statements of the function body; work memory is the caller's `work`."""
        lines: list[str] = []
        used_inputs: set[int] = set()
        one, zero = self.literal(1.0), self.literal(0.0)
        w = "work[{}]".format
        for ins in fn.instructions:
            op, i, o = ins.op, ins.inputs, ins.outputs
            if op == ca.OP_INPUT:
                port = fn.inputs[i[0]]
                used_inputs.add(i[0])
                src = port.name if port.scalar else f"{port.name}[{i[1]}]"
                lines.append(f"{w(o[0])} = {src};")
            elif op == ca.OP_OUTPUT:
                port = fn.outputs[o[0]]
                lines.append(f"{port.name}[{o[1]}] = {w(i[0])};")
            elif op == ca.OP_CONST:
                lines.append(f"{w(o[0])} = {self.literal(ins.constant)};")
            elif op in _BINARY:
                lines.append(f"{w(o[0])} = " + _BINARY[op].format(w(i[0]), w(i[1])) + ";")
            elif op in _LIBM1:
                lines.append(f"{w(o[0])} = {self.libm(_LIBM1[op])}({w(i[0])});")
            elif op in _LIBM2:
                lines.append(f"{w(o[0])} = {self.libm(_LIBM2[op])}({w(i[0])}, {w(i[1])});")
            elif op == ca.OP_NEG:
                lines.append(f"{w(o[0])} = -{w(i[0])};")
            elif op == ca.OP_SQ:
                lines.append(f"{w(o[0])} = {w(i[0])} * {w(i[0])};")
            elif op == ca.OP_TWICE:
                lines.append(f"{w(o[0])} = {w(i[0])} + {w(i[0])};")
            elif op == ca.OP_INV:
                lines.append(f"{w(o[0])} = {one} / {w(i[0])};")
            elif op == ca.OP_ASSIGN:
                lines.append(f"{w(o[0])} = {w(i[0])};")
            elif op == ca.OP_SIGN:
                a = w(i[0])
                lines.append(f"{w(o[0])} = ({a} > {zero}) ? {one} : (({a} < {zero}) ? -{one} : {zero});")
            elif op in (ca.OP_LE, ca.OP_LT):
                rel = "<=" if op == ca.OP_LE else "<"
                lines.append(f"{w(o[0])} = ({w(i[0])} {rel} {w(i[1])}) ? {one} : {zero};")
            elif op == ca.OP_IF_ELSE_ZERO:
                lines.append(f"{w(o[0])} = ({w(i[0])} != {zero}) ? {w(i[1])} : {zero};")
            else:
                raise NotImplementedError(f"CasADi operation {op} has no C printer")
        unused = [p.name for k, p in enumerate(fn.inputs) if k not in used_inputs]
        return [f"(void){name};  /* not needed by this design */" for name in unused] + lines

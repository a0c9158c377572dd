"""C printer for CasADi instruction lists, in a chosen scalar precision.

Every floating literal and libm call goes through `CPrinter`, so the float
build has `f`-suffixed literals and `sinf`/`sqrtf`/... and no double
promotion; literals are printed in the shortest form that round-trips in
the build's precision (0.01f, not 0.00999999978f).

Intermediates are LOCAL variables (`const <real> v12 = v3 * v5;`), one per
instruction (SSA), so the compiler keeps them in registers. A long body is
cut into parts (static functions); a value defined in one part and used in a
later one goes through the caller's `work` array, so `<NAME>_WORK_SIZE` is
the largest number of such values alive across one cut (1 when nothing
crosses). A statement that defines a named quantity of the derivation
carries its name as a comment (/* z2 */, /* dalpha1/dx1 */).
"""

from __future__ import annotations

import heapq
import math
import struct
from dataclasses import dataclass

import casadi as ca
import numpy as np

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
    uses_work: bool = False     # reads or writes work[] (values crossing a cut)


@dataclass(frozen=True)
class FunctionBody:
    parts: tuple[CodePart, ...]
    work_size: int              # work[] slots the body needs (0: none)


def shortest_float(x: float, precision: str) -> str:
    """The shortest decimal that rounds to x in `precision` (float: x rounded to float32 first)."""
    if precision == "float":
        return np.format_float_scientific(np.float32(x), unique=True, trim="-") if _needs_exp(x) \
            else np.format_float_positional(np.float32(x), unique=True, trim="-")
    return repr(float(x))


def _needs_exp(x: float) -> bool:
    a = abs(float(np.float32(x)))
    return a != 0.0 and (a >= 1e16 or a < 1e-4)


class CPrinter:
    def __init__(self, precision: str, real: str):
        if precision not in ("double", "float"):
            raise ValueError(precision)
        self.precision = precision
        self.real = real

    def literal(self, x: float) -> str:
        """A C literal of the scalar type: the shortest decimal that round-trips in its precision."""
        if not math.isfinite(x):
            raise FogenError(f"a constant of the design is not finite ({x!r}): it cannot be printed in C")
        if self.precision == "float":
            x32 = struct.unpack("f", struct.pack("f", x))[0]
            if not math.isfinite(x32):   # struct packs an out-of-range value as inf
                raise FogenError(f"the constant {x:.6g} of the design is beyond the range of float precision "
                                 f"(|value| <= {Precision.FLOAT.max_finite:.4g}): build in double")
            text = shortest_float(x32, "float")
            suffix = "f"
        else:
            text = repr(float(x))
            suffix = ""
        if not any(ch in text for ch in ".e"):
            text += ".0"
        return text + suffix

    def libm(self, name: str) -> str:
        return name + "f" if self.precision == "float" else name

    def parameter(self, p: Port, output: bool) -> str:
        if p.scalar and not output:
            return f"{self.real} {p.name}"
        qual = "" if output else "const "
        return f"{qual}{self.real} {p.name}[{max(p.size, 1)}]"

    # ------------------------------------------------------------------
    # the body: SSA locals, cut into parts

    def body(self, fn: GraphFunction, max_statements: int = PART_SIZE) -> FunctionBody:
        """The function's statements as parts of at most `max_statements` statements.

        gcc's optimisation time grows faster than linearly with the length of
        one function; parts keep large designs (n = 7) quick to build."""
        one, zero = self.literal(1.0), self.literal(0.0)
        labels = fn.labels or (None,) * len(fn.instructions)
        reg: dict[int, str] = {}           # CasADi work register -> current value (local, literal, scalar port)
        stmts: list[tuple[str, str | None, tuple[str, ...], tuple[int, ...], int | None]] = []
        # (text, defined local, locals read, input ports read, output port)
        scalar_port = {p.name: k for k, p in enumerate(fn.inputs) if p.scalar}   # passed by value: no copy
        counter = 0

        def opnd(k: int) -> str:
            text = reg[k]
            return f"({text})" if text.startswith("-") else text

        def locals_in(*ks: int) -> tuple[str, ...]:
            return tuple(reg[k] for k in ks if reg[k].startswith("v"))

        def ports_in(*ks: int) -> tuple[int, ...]:
            return tuple(scalar_port[reg[k]] for k in ks if reg[k] in scalar_port)

        for ins, label in zip(fn.instructions, labels):
            op, i, o = ins.op, ins.inputs, ins.outputs
            if op == ca.OP_CONST:
                reg[o[0]] = self.literal(ins.constant)
                continue
            if op == ca.OP_ASSIGN:
                reg[o[0]] = reg[i[0]]
                continue
            if op == ca.OP_OUTPUT:
                port = fn.outputs[o[0]]
                dst = f"*{port.name}" if port.scalar else f"{port.name}[{o[1]}]"
                stmts.append((f"{dst} = {reg[i[0]]};", None, locals_in(i[0]), ports_in(i[0]), o[0]))
                continue
            if op == ca.OP_INPUT:
                port = fn.inputs[i[0]]
                if port.scalar:                # a value parameter: used by name
                    reg[o[0]] = port.name
                    continue
                rhs = f"{port.name}[{i[1]}]"
                pins, reads = (i[0],), ()
            else:
                rhs = self._expression(op, i, opnd, one, zero)
                pins, reads = ports_in(*i[:_arity(op)]), locals_in(*i[:_arity(op)])
            name = f"v{counter}"
            counter += 1
            comment = f"  /* {label} */" if label else ""
            stmts.append((f"const {self.real} {name} = {rhs};{comment}", name, reads, pins, None))
            reg[o[0]] = name

        # cut into parts; values used after their part travel through work[]
        cuts = list(range(0, len(stmts), max_statements)) or [0]
        part_of = {}
        for p, start in enumerate(cuts):
            for s in stmts[start:start + max_statements]:
                if s[1]:
                    part_of[s[1]] = p
        last_use: dict[str, int] = {}
        for p, start in enumerate(cuts):
            for s in stmts[start:start + max_statements]:
                for v in s[2]:
                    last_use[v] = p
        crossing = sorted((v for v in last_use if last_use[v] > part_of[v]), key=lambda v: int(v[1:]))
        # each value takes the lowest slot free by its part (part_of grows along `crossing`):
        # loads happen at a part's start, stores at its end
        slot: dict[str, int] = {}
        n_slots = 0
        busy: list[tuple[int, int]] = []    # (last part that reads the slot, slot)
        free: list[int] = []
        stored: dict[int, list[str]] = {}   # part -> the values it stores
        for v in crossing:
            while busy and busy[0][0] <= part_of[v]:
                heapq.heappush(free, heapq.heappop(busy)[1])
            if free:
                slot[v] = heapq.heappop(free)
            else:
                slot[v], n_slots = n_slots, n_slots + 1
            heapq.heappush(busy, (last_use[v], slot[v]))
            stored.setdefault(part_of[v], []).append(v)

        parts = []
        for p, start in enumerate(cuts):
            chunk = stmts[start:start + max_statements]
            defined = {s[1] for s in chunk if s[1]}
            needed = sorted({v for s in chunk for v in s[2] if v not in defined}, key=lambda v: int(v[1:]))
            lines = [f"const {self.real} {v} = work[{slot[v]}];  /* from part {part_of[v] + 1} */" for v in needed]
            lines += [s[0] for s in chunk]
            stores = stored.get(p, [])
            lines += [f"work[{slot[v]}] = {v};  /* to part {last_use[v] + 1} */" for v in stores]
            parts.append(CodePart(tuple(lines), tuple(sorted({k for s in chunk for k in s[3]})),
                                  tuple(sorted({s[4] for s in chunk if s[4] is not None})),
                                  bool(needed or stores)))
        return FunctionBody(tuple(parts), n_slots)

    def _expression(self, op, i, opnd, one: str, zero: str) -> str:
        if op in _BINARY:
            return _BINARY[op].format(opnd(i[0]), opnd(i[1]))
        if op in _LIBM:
            name, arity = _LIBM[op]
            return f"{self.libm(name)}({', '.join(opnd(k) for k in i[:arity])})"
        a = opnd(i[0])
        if op == ca.OP_NEG:
            return f"-{a}"
        if op == ca.OP_SQ:
            return f"{a} * {a}"
        if op == ca.OP_TWICE:
            return f"{a} + {a}"
        if op == ca.OP_INV:
            return f"{one} / {a}"
        if op == ca.OP_SIGN:
            return f"({a} > {zero}) ? {one} : (({a} < {zero}) ? -{one} : {zero})"
        if op in (ca.OP_LE, ca.OP_LT):
            rel = "<=" if op == ca.OP_LE else "<"
            return f"({a} {rel} {opnd(i[1])}) ? {one} : {zero}"
        if op == ca.OP_IF_ELSE_ZERO:
            return f"({a} != {zero}) ? {opnd(i[1])} : {zero}"
        raise NotImplementedError(f"CasADi operation {op} has no C printer")


def _arity(op: int) -> int:
    if op in _BINARY or op in (ca.OP_LE, ca.OP_LT, ca.OP_IF_ELSE_ZERO):
        return 2
    if op in _LIBM:
        return _LIBM[op][1]
    return 1

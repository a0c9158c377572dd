"""sympy DAG -> CasADi SX graph -> straight-line instruction list.

CasADi is the graph compiler here: the derivation's intermediates become
shared SX nodes, `casadi.cse` merges what is still duplicated, and the SX
function's algorithm (its instruction list with register allocation) is
what the C printer (cprinter.py) writes out. CasADi's own C generator is not
used for the product because it hard-codes double libm calls and literals;
tests compare our C with CasADi's numeric evaluation of the same graph.
"""

from __future__ import annotations

import operator

import casadi as ca
import sympy as sp

from fogen.core.functions import BY_SYMPY
from fogen.core.precision import Precision
from fogen.design.dag import ExprDAG
from fogen.design.vocabulary import SmoothSign
from fogen.codegen.ir import FunctionSpec, GraphFunction, Instruction



_HALF = sp.Rational(1, 2)


class SympyToCasadi:
    """Convert sympy expressions over a DAG into SX, sharing every node.

    Every CasADi operation goes through `_apply` and every constant through `_const`,
    so BatchedSympyToCasadi can record them instead of building them one by one."""

    def __init__(self, dag: ExprDAG, leaves: dict[sp.Symbol, ca.SX], precision: str):
        self.dag = dag
        self.memo: dict[sp.Expr, ca.SX] = dict(leaves)
        # floor of eps in sg: the smallest normal number (docs/method.md#epsilon-underflow)
        self.eps_floor = Precision(precision).smallest_normal

    def __call__(self, e: sp.Expr) -> ca.SX:
        if not isinstance(e, sp.Basic):
            e = sp.sympify(e)
        hit = self.memo.get(e)
        if hit is not None:
            return hit
        if e.is_Symbol:
            if e not in self.dag.defs:
                raise KeyError(f"symbol {e} is not an input of this function")
            out = self(self.dag.defs[e])
        else:
            out = self._node(e)
        self.memo[e] = out
        return out

    def _apply(self, fn, *operands):
        return fn(*operands)

    def _const(self, v) -> ca.SX:
        return ca.SX(float(v))

    def _node(self, e: sp.Expr):
        if e.is_Number:
            return self._const(e)
        if e.is_Add:
            args = [self(a) for a in e.args]
            acc = args[0]
            for a in args[1:]:
                acc = self._apply(operator.add, acc, a)
            return acc
        if e.is_Mul:
            return self._mul(e)
        if e.is_Pow:
            return self._pow(*e.args)
        f = type(e)
        args = [self(a) for a in e.args]
        if f in BY_SYMPY:
            return self._apply(BY_SYMPY[f].casadi, args[0])
        if f is sp.sign:
            return self._apply(ca.sign, args[0])
        if f is sp.Abs:
            return self._apply(ca.fabs, args[0])
        if f is sp.Max or f is sp.Min:
            op = ca.fmax if f is sp.Max else ca.fmin
            acc = args[0]
            for a in args[1:]:
                acc = self._apply(op, acc, a)
            return acc
        if f is sp.Heaviside:   # U(s) = 1 for s >= 0 (fogen.core.symbols.unit_step)
            return self._apply(operator.ge, args[0], self._const(0))
        if f is SmoothSign:
            return self._apply(self._smooth_sign, *args)
        raise NotImplementedError(f"no CasADi translation for {f.__name__}")

    def _smooth_sign(self, z: ca.SX, eps: ca.SX) -> ca.SX:
        return SmoothSign.casadi(z, eps, self.eps_floor)

    def _mul(self, e: sp.Mul):
        coeff, factors = e.as_coeff_mul()
        num, den = [], []
        for f in factors:
            if f.is_Pow and f.exp.is_Number and f.exp.is_negative:
                den.append(self._pow(f.base, -f.exp))
            else:
                num.append(self(f))
        c = abs(coeff)
        if c.is_Rational and not c.is_Integer and c.p == 1:
            den.append(self._const(c.q))          # x/3 rather than 0.333...*x
        elif c != 1:
            num.insert(0, self._const(c))
        acc = self._product(num) if num else self._const(1)
        if den:
            acc = self._apply(operator.truediv, acc, self._product(den))
        return self._apply(operator.neg, acc) if coeff.is_negative else acc

    def _pow(self, base: sp.Expr, p: sp.Expr):
        b = self(base)
        if p.is_Integer:
            k = int(p)
            if k < 0:
                return self._apply(operator.truediv, self._const(1), self._int_power(b, -k))
            return self._int_power(b, k)
        if p == _HALF:
            return self._apply(ca.sqrt, b)
        if p == -_HALF:
            return self._apply(operator.truediv, self._const(1), self._apply(ca.sqrt, b))
        if p == 3 * _HALF:
            return self._apply(operator.mul, b, self._apply(ca.sqrt, b))
        if p == -3 * _HALF:
            return self._apply(operator.truediv, self._const(1),
                               self._apply(operator.mul, b, self._apply(ca.sqrt, b)))
        return self._apply(ca.power, b, self(p))

    def _product(self, xs: list):
        acc = xs[0]
        for x in xs[1:]:
            acc = self._apply(operator.mul, acc, x)
        return acc

    def _int_power(self, b, k: int):
        """b**k by repeated squaring: no libm pow for integer powers."""
        if k == 0:
            return self._const(1)
        result = None
        sq = b
        while k:
            if k & 1:
                result = sq if result is None else self._apply(operator.mul, result, sq)
            k >>= 1
            if k:
                sq = self._apply(operator.mul, sq, sq)
        return result


class BatchedSympyToCasadi(SympyToCasadi):
    """The same conversion with the operations recorded (values are slot numbers), then
    built by `build` with one vectorised CasADi call per graph level and operation instead
    of one Python call per node. The SX graph is the same: CasADi's simplifications look
    only at an operation's operands, not at the order nodes are made in."""

    def __init__(self, dag: ExprDAG, leaves: dict[sp.Symbol, ca.SX], precision: str):
        super().__init__(dag, {}, precision)
        self._slots: list[ca.SX | None] = []
        self._level: list[int] = []
        self._requests: list[tuple[int, object, tuple[int, ...]]] = []   # (slot, operation, operand slots)
        self._consts: dict[float, int] = {}
        for s, sx in leaves.items():
            self.memo[s] = self._leaf(sx)

    def _leaf(self, sx: ca.SX) -> int:
        self._slots.append(sx)
        self._level.append(0)
        return len(self._slots) - 1

    def _const(self, v) -> int:
        v = float(v)
        if v not in self._consts:
            self._consts[v] = self._leaf(ca.SX(v))
        return self._consts[v]

    def _apply(self, fn, *operands: int) -> int:
        level = self._level
        slot = len(level)
        self._slots.append(None)
        level.append(1 + max([level[o] for o in operands]))
        self._requests.append((slot, fn, operands))
        return slot

    def build(self) -> None:
        groups: dict[tuple[int, object], list[tuple[int, tuple[int, ...]]]] = {}
        for slot, fn, operands in self._requests:
            groups.setdefault((self._level[slot], fn), []).append((slot, operands))
        sx = self._slots
        for (_, fn), members in sorted(groups.items(), key=lambda kv: kv[0][0]):
            args = [ca.vertcat(*[sx[ops[j]] for _, ops in members]) for j in range(len(members[0][1]))]
            out = fn(*args)
            for (slot, _), node in zip(members, ca.vertsplit(out) if len(members) > 1 else [out]):
                sx[slot] = node
        self._requests.clear()

    def sx(self, value: int) -> ca.SX:
        return self._slots[value]


_NON_OPS = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}


def count_ops(f: ca.Function) -> int:
    return sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) not in _NON_OPS)


def tree_ops(dag: ExprDAG, exprs) -> int:
    """Operation count of the fully expanded trees (every intermediate written
    out at each use): what printing the formulas without sharing would cost."""
    cost: dict[sp.Symbol, int] = {}

    def size(e: sp.Expr) -> int:
        if e.is_Symbol:
            return cost.get(e, 0)
        if e.is_Atom:
            return 0
        own = max(len(e.args) - 1, 1) if (e.is_Add or e.is_Mul) else 1
        return own + sum(size(a) for a in e.args)

    for s in dag.needed(exprs):
        cost[s] = size(dag.defs[s])
    return sum(size(sp.sympify(e)) for e in exprs)


def compile_function(dag: ExprDAG, fs: FunctionSpec, precision: str) -> GraphFunction:
    """Build the SX function of `fs` and its instruction list after casadi.cse."""
    inputs, outputs, exprs = fs.inputs, fs.outputs, fs.exprs
    sx_in = [ca.SX.sym(p.name, p.size) for p in inputs]
    leaves: dict[sp.Symbol, ca.SX] = {}
    for p, sx in zip(inputs, sx_in):
        for k, s in enumerate(p.symbols):
            leaves.setdefault(s, sx[k])     # a symbol in two slots (runtime Gamma_i, symmetric): the first
    conv = BatchedSympyToCasadi(dag, leaves, precision)
    for s in dag.needed(fs.flat_exprs):
        conv(s)   # topological order keeps the recursion shallow
    values = [[conv(e) for e in es] for es in exprs]
    conv.build()
    sx_out = [ca.densify(ca.vertcat(*[conv.sx(v) for v in vs])) if vs else ca.SX(0, 1) for vs in values]
    raw = ca.Function(fs.name, sx_in, sx_out)
    # one casadi.cse over the outputs and every named intermediate: the intermediates come
    # back as the very nodes of the shared graph, so each instruction finds its name by identity
    named = [(s, sx) for s, sx in ((s, conv.sx(v)) for s, v in conv.memo.items()
                                   if isinstance(s, sp.Symbol) and s in dag.defs)
             if not sx.is_constant() and not sx.is_symbolic()]
    *cse_out, cse_named = ca.cse([*sx_out, ca.vertcat(*[sx for _, sx in named])])
    shared = ca.Function(fs.name, sx_in, [ca.densify(e) for e in cse_out])
    ids = [shared.instruction_id(k) for k in range(shared.n_instructions())]
    instr = tuple(
        Instruction(op=op, inputs=tuple(shared.instruction_input(k)), outputs=tuple(shared.instruction_output(k)),
                    constant=shared.instruction_constant(k) if op == ca.OP_CONST else None)
        for k, op in enumerate(ids)
    )
    names = [dag.label(s).text for s, _ in named]
    return GraphFunction(
        name=fs.name, doc=fs.doc, inputs=inputs, outputs=outputs, instructions=instr,
        work_size=max(shared.sz_w(), 1),
        ops_tree=tree_ops(dag, fs.flat_exprs),
        ops_graph=count_ops(raw), ops=sum(1 for op in ids if op not in _NON_OPS), function=shared, spec=fs,
        labels=instruction_labels(shared, ids, names, ca.vertsplit(cse_named) if named else []),
    )


def instruction_labels(f: ca.Function, ids: list[int], names: list[str], nodes: list[ca.SX]) -> tuple[str | None, ...]:
    """For each instruction of `f` (opcodes `ids`), the label (fogen.design.vocabulary.Label.text)
    of the named intermediate of the derivation whose node it computes, or None: `names[k]`
    is the label of `nodes[k]`, a node of f's graph; in topological order, the first name
    of a node wins."""
    by_id: dict[int, str] = {}
    for name, sx in zip(names, nodes):
        by_id.setdefault(sx.element_hash(), name)
    computed = ca.vertsplit(f.instructions_sx())
    return tuple(None if op in _NON_OPS else by_id.get(computed[k].element_hash()) for k, op in enumerate(ids))

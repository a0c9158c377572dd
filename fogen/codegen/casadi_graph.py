"""sympy DAG -> CasADi SX graph -> straight-line instruction list.

CasADi is the graph compiler here: the derivation's intermediates become
shared SX nodes, `casadi.cse` merges what is still duplicated, and the SX
function's algorithm (its instruction list with register allocation) is
what the C printer (cprinter.py) writes out. CasADi's own C generator is not
used for the product because it hard-codes double libm calls and literals;
tests compare our C with CasADi's numeric evaluation of the same graph.
"""

from __future__ import annotations

import casadi as ca
import sympy as sp

from fogen.core.functions import BY_SYMPY
from fogen.core.precision import Precision
from fogen.design.dag import ExprDAG
from fogen.design.vocabulary import SmoothSign
from fogen.codegen.ir import FunctionSpec, GraphFunction, Instruction



class SympyToCasadi:
    """Convert sympy expressions over a DAG into SX, sharing every node."""

    def __init__(self, dag: ExprDAG, leaves: dict[sp.Symbol, ca.SX], precision: str):
        self.dag = dag
        self.memo: dict[sp.Expr, ca.SX] = dict(leaves)
        # floor of eps in sg: the smallest normal number (docs/method.md#epsilon-underflow)
        self.eps_floor = Precision(precision).smallest_normal

    def __call__(self, e: sp.Expr) -> ca.SX:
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

    def _node(self, e: sp.Expr) -> ca.SX:
        if e.is_Number:
            return ca.SX(float(e))
        if e.is_Add:
            args = [self(a) for a in e.args]
            acc = args[0]
            for a in args[1:]:
                acc = acc + a
            return acc
        if e.is_Mul:
            return self._mul(e)
        if e.is_Pow:
            return self._pow(*e.args)
        f = type(e)
        args = [self(a) for a in e.args]
        if f in BY_SYMPY:
            return BY_SYMPY[f].casadi(args[0])
        if f is sp.sign:
            return ca.sign(args[0])
        if f is sp.Abs:
            return ca.fabs(args[0])
        if f is sp.Max or f is sp.Min:
            op = ca.fmax if f is sp.Max else ca.fmin
            acc = args[0]
            for a in args[1:]:
                acc = op(acc, a)
            return acc
        if f is sp.Heaviside:   # U(s) = 1 for s >= 0 (fogen.core.symbols.unit_step)
            return args[0] >= 0
        if f is SmoothSign:
            return SmoothSign.casadi(*args, self.eps_floor)
        raise NotImplementedError(f"no CasADi translation for {f.__name__}")

    def _mul(self, e: sp.Mul) -> ca.SX:
        coeff, factors = e.as_coeff_mul()
        num, den = [], []
        for f in factors:
            if f.is_Pow and f.exp.is_Number and f.exp < 0:
                den.append(self._pow(f.base, -f.exp))
            else:
                num.append(self(f))
        c = abs(coeff)
        if c.is_Rational and not c.is_Integer and c.p == 1:
            den.append(ca.SX(float(c.q)))          # x/3 rather than 0.333...*x
        elif c != 1:
            num.insert(0, ca.SX(float(c)))
        acc = _product(num) if num else ca.SX(1.0)
        if den:
            acc = acc / _product(den)
        return -acc if coeff < 0 else acc

    def _pow(self, base: sp.Expr, p: sp.Expr) -> ca.SX:
        b = self(base)
        if p.is_Integer:
            k = int(p)
            if k < 0:
                return 1.0 / _int_power(b, -k)
            return _int_power(b, k)
        if p == sp.Rational(1, 2):
            return ca.sqrt(b)
        if p == sp.Rational(-1, 2):
            return 1.0 / ca.sqrt(b)
        if p == sp.Rational(3, 2):
            return b * ca.sqrt(b)
        if p == sp.Rational(-3, 2):
            return 1.0 / (b * ca.sqrt(b))
        return ca.power(b, self(p))


def _product(xs: list[ca.SX]) -> ca.SX:
    acc = xs[0]
    for x in xs[1:]:
        acc = acc * x
    return acc


def _int_power(b: ca.SX, k: int) -> ca.SX:
    """b**k by repeated squaring: no libm pow for integer powers."""
    if k == 0:
        return ca.SX(1.0)
    result = None
    sq = b
    while k:
        if k & 1:
            result = sq if result is None else result * sq
        k >>= 1
        if k:
            sq = sq * sq
    return result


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
    conv = SympyToCasadi(dag, leaves, precision)
    for s in dag.needed(fs.flat_exprs):
        conv(s)   # topological order keeps the recursion shallow
    sx_out = [ca.densify(ca.vertcat(*[conv(e) for e in es])) if es else ca.SX(0, 1) for es in exprs]
    raw = ca.Function(fs.name, sx_in, sx_out)
    shared = ca.Function(fs.name, sx_in, [ca.densify(e) for e in ca.cse(sx_out)])
    instr = tuple(
        Instruction(
            op=shared.instruction_id(k),
            inputs=tuple(shared.instruction_input(k)),
            outputs=tuple(shared.instruction_output(k)),
            constant=shared.instruction_constant(k) if shared.instruction_id(k) == ca.OP_CONST else None,
        )
        for k in range(shared.n_instructions())
    )
    return GraphFunction(
        name=fs.name, doc=fs.doc, inputs=inputs, outputs=outputs, instructions=instr,
        work_size=max(shared.sz_w(), 1),
        ops_tree=tree_ops(dag, fs.flat_exprs),
        ops_graph=count_ops(raw), ops=count_ops(shared), function=shared, spec=fs,
        labels=instruction_labels(shared, conv, dag),
    )


def _structural_keys(roots) -> dict[int, int]:
    """element_hash -> a hash of the node's structure (operation, constant or
    symbol, and its operands' keys): equal for the equal subgraphs casadi.cse
    rebuilt. Iterative, so deep graphs do not hit the recursion limit."""
    keys: dict[int, int] = {}
    stack = list(roots)
    while stack:
        node = stack[-1]
        h = node.element_hash()
        if h in keys:
            stack.pop()
            continue
        deps = [node.dep(k) for k in range(node.n_dep())]
        todo = [d for d in deps if d.element_hash() not in keys]
        if todo:
            stack.extend(todo)
            continue
        stack.pop()
        if node.is_symbolic():
            leaf = ("sym", node.name())
        elif node.is_constant():
            leaf = ("const", float(node))
        else:
            leaf = ("op", node.op())
        keys[h] = hash((leaf, *(keys[d.element_hash()] for d in deps)))
    return keys


def instruction_labels(f: ca.Function, conv: SympyToCasadi, dag: ExprDAG) -> tuple[str | None, ...]:
    """For each instruction of `f`, the label (fogen.design.vocabulary.Label.text)
    of the named intermediate of the derivation whose SX node it computes, or None.
    A node is recognised by identity, else by structure (casadi.cse may rebuild it)."""
    named = [(s, sx) for s, sx in conv.memo.items()
             if isinstance(s, sp.Symbol) and s in dag.defs and sx.is_scalar() and not sx.is_constant()
             and not sx.is_symbolic()]
    nodes = f.instructions_sx()
    ops = [f.instruction_id(k) for k in range(f.n_instructions())]
    computed = [nodes[k] for k, op in enumerate(ops) if op not in _NON_OPS]
    keys = _structural_keys([sx for _, sx in named] + computed)
    by_id: dict[int, str] = {}
    by_key: dict[int, str] = {}
    for s, sx in named:                  # topological order: the first name of a node wins
        by_id.setdefault(sx.element_hash(), dag.label(s).text)
        by_key.setdefault(keys[sx.element_hash()], dag.label(s).text)
    out: list[str | None] = []
    for k, op in enumerate(ops):
        if op in _NON_OPS:
            out.append(None)
            continue
        h = nodes[k].element_hash()
        out.append(by_id.get(h) or by_key.get(keys[h]))
    return tuple(out)

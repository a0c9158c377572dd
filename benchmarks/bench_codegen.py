"""Code generation cost and size for strict-feedback chains of order n = 2..7.

For each n: wall time of derive (sympy), emit (CasADi graph + C printer,
integrator design), gcc -O2 of the whole emitted file (expression functions,
integrator, step and simulation driver), and operation counts of the controller's two
run-time function (control_law: u and every adaptive law):

  tree   the formulas written out without any sharing (what printing the
         expanded sympy expressions would cost)
  graph  the derivation's DAG as handed to CasADi
  fogen  what fogen emits (casadi.cse of the graph)
  ca-cse CasADi's own cse() applied to the *tree* (no sharing from fogen's
         derivation), where the tree is small enough to build (n <= 5)

Run: python benchmarks/bench_codegen.py [--max-n 7] [--smoke]

--smoke: n = 2 only (the tests run it).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fogen.codegen.casadi_graph import SympyToCasadi, count_ops  # noqa: E402
from fogen.toolchain.cbuild import find_cc  # noqa: E402
from fogen.design.derive import derive  # noqa: E402
from fogen.codegen.emit import emit  # noqa: E402
from fogen.design.model import build_model  # noqa: E402
from fogen.frontend.spec import DesignSpec, IntegratorSpec, PlantSpec  # noqa: E402
from fogen.core.symbols import states  # noqa: E402


def chain(n: int) -> PlantSpec:
    x = states(n)
    phi = tuple((sp.sin(x[i]) + x[i] ** 2 * x[0] / (1 + x[i] ** 2),) for i in range(n))
    q = list(range(1, n + 1))
    return PlantSpec(
        name=f"chain{n}", alpha=sp.Rational(9, 10), phi=phi, g=sp.Integer(1),
        design=DesignSpec(c=(sp.Integer(2),) * n, Gamma=tuple(sp.ImmutableMatrix(sp.eye(k)) for k in q),
                          lam=(sp.Integer(1),) * (n - 1), eta=sp.Integer(1), a=sp.Integer(1)),
        integrator=IntegratorSpec(sp.Rational(1, 100), sp.Integer(10**4), sp.Rational(1, 10**9)),
        spec_hash="bench")


class _Unshared(SympyToCasadi):
    """Tree conversion: a fresh SX node for every occurrence (no memo)."""

    def __call__(self, e):
        e = sp.sympify(e)
        if e in self.leaves:
            return self.leaves[e]
        return self._node(e)


def casadi_cse_of_tree(ctrl, exprs) -> int:
    base = sorted(ctrl.dag.base, key=sp.default_sort_key)
    sym = ca.SX.sym("b", len(base))
    leaves = {b: sym[k] for k, b in enumerate(base)}
    conv = _Unshared(ctrl.dag, leaves, "double")
    conv.leaves = leaves
    trees = [ctrl.dag.expand(e) for e in exprs]
    out = ca.vertcat(*[conv(t) for t in trees])
    return count_ops(ca.Function("f", [sym], ca.cse([out])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=7)
    ap.add_argument("--tree-max-n", type=int, default=5, help="largest n for the ca-cse-of-tree column")
    ap.add_argument("--smoke", action="store_true", help="n = 2 only (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.max_n = 2
    print(f"{'n':>2} {'derive s':>9} {'emit s':>7} {'gcc s':>6} {'total s':>8} "
          f"{'tree ops':>12} {'graph ops':>10} {'fogen ops':>10} {'ca-cse ops':>10} {'fogen/ca-cse':>12}")
    for n in range(2, args.max_n + 1):
        t0 = time.perf_counter()
        ctrl = derive(build_model(chain(n)))
        t1 = time.perf_counter()
        code = emit(ctrl)
        t2 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            for name, text in code.files.items():
                (Path(tmp) / name).write_text(text)
            subprocess.run([find_cc(), "-std=c99", "-O2", "-c", f"chain{n}.c"], cwd=tmp, check=True)
        t3 = time.perf_counter()
        fns = [f for f in code.functions if f.name == "control_law"]
        tree = sum(f.ops_tree for f in fns)
        graph = sum(f.ops_graph for f in fns)
        ours = sum(f.ops for f in fns)
        ref = casadi_cse_of_tree(ctrl, [ctrl.u, *ctrl.adaptive_law]) if n <= args.tree_max_n else None
        ratio = f"{ours / ref:12.3f}" if ref else f"{'-':>12}"
        print(f"{n:>2} {t1 - t0:9.2f} {t2 - t1:7.2f} {t3 - t2:6.2f} {t3 - t0:8.2f} "
              f"{tree:>12} {graph:>10} {ours:>10} {ref if ref else '-':>10} {ratio}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

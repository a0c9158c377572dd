"""Code generation cost and size for strict-feedback chains of order n, this tree against a baseline.

For each n (specs: tests/support/helpers.py:chain_spec) and each of two generators, this
tree and an older revision of it (--baseline, exported with `git archive`), measured in
the same run, each (generator, n) in its own process after a warm-up build of a chain2:

  derive  s   sympy derivation (fogen.design.derive)
  emit    s   CasADi graphs, C printer, templates (fogen.codegen.emit)
  gcc     s   the host build verify and simulate run: fogen.toolchain.cbuild.compile_shared
              (its flags and optimisation level) of the whole emitted file, cold cache
  ops         operations of the controller's run-time function control_law (u and every
              adaptive law) as emitted

and, for this tree only:

  tree        the same formulas written out without any sharing (the expanded sympy trees)
  ca-cse      CasADi's own cse() applied to the tree (no sharing from fogen's derivation),
              where building the tree finishes within --timeout (n <= --tree-max-n)

A (generator, n) that exceeds --timeout is shown as "> timeout" and the larger n of that
generator are skipped. Times are wall clock on a shared machine: the ratio columns compare
the two generators measured one after the other in this run.

Run: python benchmarks/bench_codegen.py [--max-n 8] [--baseline REV] [--tree-max-n 5] [--timeout S]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASELINE = "3f9313b"          # the generator before issue 21 item 4 ("Codegen for large n")

# One measurement in a fresh process, importing fogen from the tree given as argv[1].
MEASURE = r"""
import json, os, resource, shutil, sys, tempfile, time
root, n = sys.argv[1], int(sys.argv[2])
sys.path[:0] = [root, os.path.join(root, "tests")]
os.environ["FOGEN_CACHE"] = tempfile.mkdtemp(prefix="bench-codegen-")     # cold compile cache
from support.helpers import chain_spec
from fogen.design.model import build_model
from fogen.design.derive import derive
from fogen.codegen.emit import emit
from fogen.toolchain.cbuild import compile_shared
compile_shared(emit(derive(build_model(chain_spec(2, name="warmup")))).files, "warmup.c")   # warm-up
def cpu():
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime
t0, c0 = time.perf_counter(), cpu()
ctrl = derive(build_model(chain_spec(n)))
t1 = time.perf_counter()
code = emit(ctrl)
t2 = time.perf_counter()
compile_shared(code.files, f"chain{n}.c")
t3, c3 = time.perf_counter(), cpu()
law = next(f for f in code.functions if f.name == "control_law")
print(json.dumps(dict(derive=t1 - t0, emit=t2 - t1, gcc=t3 - t2, cpu=c3 - c0, ops=law.ops, tree=law.ops_tree)))
shutil.rmtree(os.environ["FOGEN_CACHE"])
"""

# CasADi's cse() of the expanded tree of control_law (this tree only).
TREE_CSE = r"""
import json, sys
root, n = sys.argv[1], int(sys.argv[2])
sys.path[:0] = [root, root + "/tests"]
import casadi as ca
import sympy as sp
from support.helpers import chain_spec
from fogen.codegen.casadi_graph import SympyToCasadi, count_ops
from fogen.design.derive import derive
from fogen.design.model import build_model


class Unshared(SympyToCasadi):
    # tree conversion: a fresh SX node for every occurrence (no memo)
    def __call__(self, e):
        e = sp.sympify(e)
        return self.memo[e] if e in self.memo else self._node(e)


ctrl = derive(build_model(chain_spec(n)))
base = sorted(ctrl.dag.base, key=sp.default_sort_key)
sym = ca.SX.sym("b", len(base))
conv = Unshared(ctrl.dag, {b: sym[k] for k, b in enumerate(base)}, "double")
out = ca.vertcat(*[conv(ctrl.dag.expand(e)) for e in (ctrl.u, *ctrl.adaptive_law)])
print(json.dumps(dict(ca_cse=count_ops(ca.Function("f", [sym], ca.cse([out]))))))
"""


def run(script: str, tree: Path, n: int, timeout: float) -> dict | None:
    """The JSON a measurement prints, or None when it took longer than `timeout`."""
    try:
        proc = subprocess.run([sys.executable, "-c", script, str(tree), str(n)], capture_output=True, text=True,
                              timeout=timeout, cwd=tree)
    except subprocess.TimeoutExpired:
        return None
    if proc.returncode != 0:
        raise SystemExit(f"measurement failed ({tree}, n = {n}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def export(rev: str, into: Path) -> Path:
    """The tree of git revision `rev` of this repository, written into `into`."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def series(script: str, tree: Path, ns, timeout: float, label: str) -> dict[int, dict | None]:
    """One measurement per n, up to the first that does not finish in `timeout`."""
    out: dict[int, dict | None] = {}
    for n in ns:
        print(f"[codegen] {label} n = {n}", file=sys.stderr, flush=True)
        out[n] = run(script, tree, n, timeout)
        if out[n] is None:
            break
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=8)
    ap.add_argument("--baseline", default=BASELINE, help="git revision of the generator to compare with")
    ap.add_argument("--tree-max-n", type=int, default=5, help="largest n for the ca-cse-of-tree column")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per (generator, n) measurement")
    args = ap.parse_args()
    ns = range(2, args.max_n + 1)
    with tempfile.TemporaryDirectory(prefix="bench-codegen-") as tmp:
        old = series(MEASURE, export(args.baseline, Path(tmp)), ns, args.timeout, args.baseline)
        new = series(MEASURE, ROOT, ns, args.timeout, "this tree")
        cse = series(TREE_CSE, ROOT, range(2, min(args.max_n, args.tree_max_n) + 1), args.timeout, "ca-cse")

    def cell(d, key: str, fmt: str = ".2f") -> str:
        """A value of a measurement; '> timeout' when it did not finish, '-' when it was skipped."""
        if d:
            return format(d[key], fmt)
        return f"> {args.timeout:.0f}" if d is None else "-"

    for d in (*old.values(), *new.values()):
        if d:
            d["total"] = d["derive"] + d["emit"] + d["gcc"]
    print(f"Wall seconds (and CPU seconds of the whole measurement, gcc included) and operation counts of "
          f"control_law, before (`{args.baseline}`) and after (this tree); '> {args.timeout:.0f}': the "
          f"measurement did not finish in that time.\n")
    print("| n | derive s before | after | emit s before | after | gcc s before | after | total s before | after "
          "| cpu s before | after | speed-up | tree ops | ops before | after | ca-cse ops | after / ca-cse |")
    print("|" + "---|" * 17)
    for n in ns:
        o, w = old.get(n, False), new.get(n, False)
        ref = cse.get(n, False)
        speed = f"{o['total'] / w['total']:.1f}x" if (o and w) else "-"
        ratio = f"{w['ops'] / ref['ca_cse']:.3f}" if (w and ref) else "-"
        cols = [cell(d, k) for k in ("derive", "emit", "gcc", "total", "cpu") for d in (o, w)]
        print(f"| {n} | " + " | ".join(cols) + f" | {speed} | {cell(w, 'tree', 'd')} | {cell(o, 'ops', 'd')} "
              f"| {cell(w, 'ops', 'd')} | {cell(ref, 'ca_cse', 'd')} | {ratio} |", flush=True)


if __name__ == "__main__":
    main()

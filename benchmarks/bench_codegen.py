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
generator are skipped. Times are wall clock on a shared machine (cpu: the CPU seconds of
the three stages, gcc's included, less sensitive to the load); the speed-up compares the two
generators measured one after the other in this run.

For the chains whose emitted C fogen builds below -O2 (fogen.toolchain.compilers.host_opt),
a second table: gcc's CPU seconds and ns per <name>_step (bench_emitted's step timer) at
-O2, -O1 and -Og, the cost of the lower level on the host.

Run: python benchmarks/bench_codegen.py [--max-n 8] [--baseline REV] [--tree-max-n 5] [--timeout S] [--smoke]

--smoke: n = 2 only, this tree only (no baseline; the tests run it).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from bench_emitted import STEP_TIMER, min_ns  # noqa: E402
from fogen.toolchain.compilers import (  # noqa: E402
    HOST_OPT, HOST_OPT_LARGE, LARGE_SOURCE, STRICT_FLAGS, host_cc, host_opt)

BASELINE = "3f9313b"          # the generator before issue 21 item 4 ("Codegen for large n")
HOST_LEVELS = ("-O2", "-O1", "-Og")   # the host-cost table: gcc time and step time of each

# One measurement in a fresh process, importing fogen from the tree given as argv[1].
MEASURE = r"""
import dataclasses, json, os, resource, shutil, sys, tempfile, time
root, n = sys.argv[1], int(sys.argv[2])
sys.path[:0] = [root, os.path.join(root, "tests")]
os.environ["FOGEN_CACHE"] = tempfile.mkdtemp(prefix="bench-codegen-")     # cold compile cache
from support.helpers import chain_spec
from fogen.design.model import build_model
from fogen.design.derive import derive
from fogen.codegen.emit import emit
from fogen.toolchain.cbuild import compile_shared
warm = dataclasses.replace(chain_spec(2), name="warmup")          # caches, templates, imports
compile_shared(emit(derive(build_model(warm))).files, "warmup.c")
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
if len(sys.argv) > 3:                   # keep the emitted files (the host-cost table)
    os.makedirs(sys.argv[3], exist_ok=True)
    for name, text in code.files.items():
        with open(os.path.join(sys.argv[3], name), "w") as fh:
            fh.write(text)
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


def run(script: str, tree: Path, n: int, timeout: float, *extra: str) -> dict | None:
    """The JSON a measurement prints, or None when it took longer than `timeout`."""
    try:
        proc = subprocess.run([sys.executable, "-c", script, str(tree), str(n), *extra], capture_output=True,
                              text=True, timeout=timeout, cwd=tree)
    except subprocess.TimeoutExpired:
        return None
    if proc.returncode != 0:
        raise SystemExit(f"measurement failed ({tree}, n = {n}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def export(rev: str, into: Path) -> Path:
    """The tree of git revision `rev` of this repository, written into `into`."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    into.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def series(script: str, tree: Path, ns, timeout: float, label: str, keep: Path | None = None
           ) -> dict[int, dict | None]:
    """One measurement per n, up to the first that does not finish in `timeout`; with `keep`,
    the emitted files of chain n go to keep/chain<n>."""
    out: dict[int, dict | None] = {}
    for n in ns:
        print(f"[codegen] {label} n = {n}", file=sys.stderr, flush=True)
        out[n] = run(script, tree, n, timeout, *([str(keep / f"chain{n}")] if keep else []))
        if out[n] is None:
            break
    return out


def host_cost(folder: Path, name: str, opts=HOST_LEVELS) -> dict[str, tuple[float, float]]:
    """opt -> (CPU seconds of gcc building the emitted C with the strict flags, ns per <name>_step of
    that build: bench_emitted's timer, NO_SIM, the minimum over alternating runs)."""
    (folder / "timer.c").write_text(STEP_TIMER.format(name=name, NAME=name.upper()))
    seconds, exes = {}, {}
    for opt in opts:
        obj, exes[opt] = folder / f"{name}{opt}.o", folder / f"timer{opt}"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([host_cc(), *STRICT_FLAGS, opt, f"-D{name.upper()}_NO_SIM", "-c", str(folder / f"{name}.c"),
                        "-o", str(obj)], check=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        seconds[opt] = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        subprocess.run([host_cc(), "-std=c99", "-O2", f"-D{name.upper()}_NO_SIM", f"-I{folder}",
                        str(folder / "timer.c"), str(obj), "-o", str(exes[opt]), "-lm"], check=True)
    ns = min_ns(exes, 2000, 5, 3)
    return {opt: (seconds[opt], ns[opt]) for opt in opts}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=8)
    ap.add_argument("--baseline", default=BASELINE, help="git revision of the generator to compare with")
    ap.add_argument("--tree-max-n", type=int, default=5, help="largest n for the ca-cse-of-tree column")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per (generator, n) measurement")
    ap.add_argument("--smoke", action="store_true", help="n = 2 only, no baseline (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.max_n = args.tree_max_n = 2
    ns = range(2, args.max_n + 1)
    with tempfile.TemporaryDirectory(prefix="bench-codegen-") as tmp:
        old = {} if args.smoke else series(MEASURE, export(args.baseline, Path(tmp) / "baseline"), ns,
                                           args.timeout, args.baseline)
        new = series(MEASURE, ROOT, ns, args.timeout, "this tree", keep=Path(tmp) / "emitted")
        cse = series(TREE_CSE, ROOT, range(2, min(args.max_n, args.tree_max_n) + 1), args.timeout, "ca-cse")
        print_stages(old, new, cse, ns, args)
        emitted = {n: Path(tmp) / "emitted" / f"chain{n}" for n, d in new.items() if d}
        large = [n for n, d in emitted.items() if host_opt((d / f"chain{n}.c").read_text()) != HOST_OPT]
        print_host_cost({n: host_cost(emitted[n], f"chain{n}") for n in large})
    return 0


def print_stages(old: dict, new: dict, cse: dict, ns, args) -> None:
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


def print_host_cost(cost: dict) -> None:
    if not cost:
        return
    print(f"\nThe host build of the larger chains (this tree): fogen builds a source over "
          f"{LARGE_SOURCE} characters at {HOST_OPT_LARGE} instead of {HOST_OPT} "
          f"(fogen.toolchain.compilers.host_opt). CPU seconds of gcc (the emitted C, strict flags) "
          f"and ns per `<name>_step` (NO_SIM, min over alternating runs) at each level; the firmware "
          f"build (-Os, the emitted Makefile) is not affected.\n")
    print("| n | " + " | ".join(f"gcc s {o}" for o in HOST_LEVELS) + " | "
          + " | ".join(f"ns/step {o}" for o in HOST_LEVELS) + " |")
    print("|" + "---|" * (1 + 2 * len(HOST_LEVELS)))
    for n, c in cost.items():
        print(f"| {n} | " + " | ".join(f"{c[o][0]:.2f}" for o in HOST_LEVELS) + " | "
              + " | ".join(f"{c[o][1]:.0f}" for o in HOST_LEVELS) + " |", flush=True)


if __name__ == "__main__":
    sys.exit(main())

"""The emitted C, an old generator against this one, measured in the same run.

The old generator is a git revision of this repository checked out into a
temporary worktree (`git worktree add`); both generators emit the same specs
(examples/paper_second_order.yaml, examples/chua_hartley.yaml, a 5th-order chain)
in double and float, and the same harnesses measure both:

  size     .text per public function and stack per public function (own frame plus
           the deepest chain of the object's own callees; libm/libgcc not included),
           host gcc -O2 and Cortex-M4F (-Os, the registry's firmware flags), -D<NAME>_NO_SIM;
           the whole firmware object as `make cortex-m4` builds it (each generator's
           own Makefile); <NAME>_WORK_SIZE;
  host     ns per <name>_step (gcc and clang -O2, NO_SIM; the minimum over alternating runs
           of 2x10^4-step loops on a fixed state trajectory) and floating-point operations per step (each
           generator's own count);
  qemu     instructions per <name>_step on the Cortex-M4F (QEMU mps2-an386,
           -singlestep -d exec: every executed instruction is one trace line; the
           difference of a 120-step and a 20-step run over 100), and the sampling
           rate that leaves at 168 MHz (1 instruction per cycle: an upper bound;
           floating-point divides, loads and branches take more);
  integ    ns per step of the integrator alone (one component, D^alpha y = -y) for
           M = 35, 37, 42 modes, gcc and clang -O2 (strict flags), against the
           dependent-add floor (M + K + 1) x the latency of one add, measured here.

Run:  python benchmarks/bench_emitted.py [--old REV] [--skip-qemu] [--quick] [--smoke]
(--smoke: this tree against itself, paper_second_order, no QEMU, a few hundred steps; the tests run it.)
(OPENBLAS_NUM_THREADS=1 speeds up the kernel design on a loaded machine.)
"""

from __future__ import annotations

import argparse
import math
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import numpy as np  # noqa: E402

from fogen.toolchain.compilers import C_WARNINGS, CORTEX_M4_CPU, FIRMWARE_CODEGEN, WARNINGS  # noqa: E402

OLD_DEFAULT = "bf01a11"          # the generator before issue 11 ("Emitted C, second generation")
SPECS = ("paper_second_order", "chua_hartley", "chain5")
STRICT = ("-std=c99", *WARNINGS, *C_WARNINGS)
ARM = ("arm-none-eabi-gcc", "-std=c99", *CORTEX_M4_CPU, *FIRMWARE_CODEGEN)
CLOCK_HZ = 168e6

EMIT = r"""
import json, sys
sys.path.insert(0, "tests")
from pathlib import Path
from fogen.frontend.spec import load_spec
from fogen.design.model import build_model
from fogen.design.derive import derive
from fogen.codegen.emit import emit
from fogen.checks.report import step_ops
name, out = sys.argv[1], Path(sys.argv[2])
if name.startswith("chain"):
    from support.helpers import chain_spec
    spec = chain_spec(int(name[5:]))
else:
    spec = load_spec(f"examples/{name}.yaml")
ctrl = derive(build_model(spec))
info = {}
for prec in ("double", "float"):
    code = emit(ctrl, prec)
    d = out / prec
    d.mkdir(parents=True, exist_ok=True)
    for f, text in code.files.items():
        (d / f).write_text(text)
    st = step_ops(code)
    info[prec] = {"name": code.name, "work": code.sizes["WORK_SIZE"], "ops_step": st.total,
                  "ops_control_law": st.control_law}
print(json.dumps(info))
"""

INTEG = r"""
import json, sys
sys.path.insert(0, "tests")
from pathlib import Path
from support.c_integrator import translation_unit
from fogen.fractional.fixed_memory import design_scheme
out = Path(sys.argv[1])
found = {}
for alpha, tol in ((0.5, 1e-9), (0.9, 1e-9), (0.5, 1e-10), (0.9, 1e-10), (0.7, 1e-9), (0.3, 1e-9), (0.7, 1e-10)):
    for horizon in (1e2, 3e2, 1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6):
        s = design_scheme(alpha, 0.01, horizon, tol, graded_startup=False)
        if s.M in (35, 37, 42) and s.M not in found:
            found[s.M] = (alpha, horizon, tol)
            (out / f"fi{s.M}.c").write_text(translation_unit(s, 1))
    if len(found) == 3:
        break
print(json.dumps(found))
"""

STEP_TIMER = r"""#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "{name}.h"
#define NS 4096
static {name}_real X[NS][{NAME}_NX];
static {name}_ctrl c;
static double now(void) {{ struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec; }}
int main(int argc, char **argv)
{{
    const long n = atol(argv[1]);
    const int reps = atoi(argv[2]);
    {name}_real est0[{NAME}_NEST] = {{ 0 }}, u = 0;
    double best = 1e30, acc = 0.0;
    long k;
    int r, i;
    for (k = 0; k < NS; ++k)
        for (i = 0; i < {NAME}_NX; ++i)
            X[k][i] = ({name}_real)(0.4 * sin(0.013 * (double)k + (double)i) + 0.05);
    for (r = 0; r < reps; ++r) {{
        double t0, t1;
        {name}_init(&c, {NAME}_H, est0);
        for (k = 0; k < 64; ++k) {name}_step(&c, ({name}_real)k * {NAME}_H, X[k], ({name}_real)0.1, ({name}_real)0, &u);
        t0 = now();
        for (k = 64; k < 64 + n; ++k) {{
            {name}_step(&c, ({name}_real)k * {NAME}_H, X[k % NS], ({name}_real)0.1, ({name}_real)0, &u);
            acc += (double)u;
        }}
        t1 = now();
        if (t1 - t0 < best) best = t1 - t0;
    }}
    printf("%.4f %g\n", 1e9 * best / (double)n, acc);
    return 0;
}}
"""

QEMU_STEPS = r"""#include "fogen_target.h"
#include "{name}.h"
static const {name}_real X[{n}][{NAME}_NX] = {{ {table} }};
static {name}_ctrl c;
int main(void)
{{
    {name}_real est0[{NAME}_NEST] = {{ 0 }}, u = 0;
    int k;
    {name}_init(&c, {NAME}_H, est0);
    for (k = 0; k < NSTEPS; ++k) {{
        {name}_step(&c, ({name}_real)k * {NAME}_H, X[k], ({name}_real)0.1, ({name}_real)0, &u);
    }}
    return u == u ? 0 : 1;
}}
"""

INTEG_TIMER = r"""#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
long fx_run(int problem, const double *par, const double *y0, int graded,
            double t_end, long max_nodes, double *t_out, double *y_out, int *flag_out);
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec; }
int main(int argc, char **argv)
{
    const long n = atol(argv[1]);
    const int reps = atoi(argv[2]);
    double par[1] = { 1.0 }, y0[1] = { 1.0 }, best = 1e30;
    int r;
    (void)argc;
    for (r = 0; r < reps; ++r) {
        const double t0 = now();
        const long got = fx_run(0, par, y0, 0, (double)n * 0.01, n, 0, 0, 0);
        const double t1 = now();
        if (got != n) return 2;
        if (t1 - t0 < best) best = t1 - t0;
    }
    printf("%.4f\n", 1e9 * best / (double)n);
    return 0;
}
"""

ADD_LATENCY = r"""#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec; }
int main(int argc, char **argv)
{
    const long n = atol(argv[1]);
    volatile double seed = 1e-300;
    double v[16], acc = 0.0, best = 1e30;
    long i;
    int r;
    (void)argc;
    for (i = 0; i < 16; ++i) v[i] = seed * (double)i;
    for (r = 0; r < 7; ++r) {
        const double t0 = now();
        for (i = 0; i < n; ++i) acc += v[i & 15];       /* one dependent chain (strict IEEE order) */
        {
            const double t1 = now();
            if (t1 - t0 < best) best = t1 - t0;
        }
    }
    printf("%.5f %g\n", 1e9 * best / (double)n, acc);
    return 0;
}
"""


def sh(cmd, cwd=None, env=None, check=True) -> str:
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True)
    if check and p.returncode != 0:
        raise RuntimeError(f"failed: {' '.join(map(str, cmd))}\n{p.stdout}{p.stderr}")
    return p.stdout


def generator_tree(rev: str, work: Path) -> Path:
    tree = work / f"gen-{rev}"
    if not tree.exists():
        sh(["git", "-C", ROOT, "worktree", "add", "--detach", tree, rev])
    return tree


def emit_all(tree: Path, out: Path, specs) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    info = {}
    for name in specs:
        info[name] = json.loads(sh([sys.executable, "-c", EMIT, name, out / name], cwd=tree, env=env).strip())
    return info


# --------------------------------------------------------------------------
# sizes and stacks


def nm_sizes(nm: str, obj: Path, prefix: str) -> dict[str, int]:
    out = {}
    for line in sh([nm, "-S", obj]).splitlines():
        p = line.split()
        if len(p) == 4 and p[2] == "T" and p[3].startswith(prefix + "_"):
            out[p[3]] = int(p[1], 16)
    return out


def stacks(obj: Path) -> dict[str, int]:
    """Worst-case stack per function over the object's call graph (gcc .su + .ci)."""
    frames = {}
    for line in obj.with_suffix(".su").read_text().splitlines():
        f = line.split("\t")
        frames[f[0].rsplit(":", 1)[-1]] = int(f[1])
    calls: dict[str, set[str]] = {}
    for a, b in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', obj.with_suffix(".ci").read_text()):
        calls.setdefault(a.rsplit(":", 1)[-1], set()).add(b.rsplit(":", 1)[-1])
    memo: dict[str, int] = {}

    def worst(f):
        if f not in memo:
            memo[f] = frames.get(f, 0) + max((worst(g) for g in calls.get(f, ()) if g in frames), default=0)
        return memo[f]

    return {f: worst(f) for f in frames}


def text_size(tool: str, obj: Path) -> int:
    return int(sh([tool, "-B", "-d", obj]).splitlines()[1].split()[0])


def objects(d: Path, name: str) -> dict:
    """host and cm4 NO_SIM objects of one emitted folder: per-function code and stack, .text."""
    res = {}
    src = d / f"{name}.c"
    nosim = f"-D{name.upper()}_NO_SIM"
    for target, cmd, nm, size in (
            ("host", ["gcc", *STRICT, "-O2"], "nm", "size"),
            ("cm4", [*ARM, *WARNINGS], "arm-none-eabi-nm", "arm-none-eabi-size")):
        obj = d / f"{name}_{target}.o"
        sh([*cmd, nosim, "-fstack-usage", "-fcallgraph-info=su", "-c", src, "-o", obj])
        st = stacks(obj)
        code = nm_sizes(nm, obj, name)
        res[target] = {"text": text_size(size, obj), "code": code, "stack": {f: st.get(f, 0) for f in code}}
    sh(["make", "-s", "cortex-m4"], cwd=d)
    res["make_cortex_m4_text"] = text_size("arm-none-eabi-size", d / f"{name}_cm4.o")
    return res


# --------------------------------------------------------------------------
# host timing


def step_timer(d: Path, name: str, cc: str = "gcc") -> Path:
    """The step-timing program of one emitted folder (built once)."""
    src = d / "timer.c"
    src.write_text(STEP_TIMER.format(name=name, NAME=name.upper()))
    exe = d / f"timer_{cc}"
    if not exe.exists():
        sh([cc, "-std=c99", "-O2", f"-D{name.upper()}_NO_SIM", f"-I{d}", src, d / f"{name}.c", "-o", exe, "-lm"])
    return exe


def min_ns(exes: dict, n: int, reps: int, rounds: int) -> dict:
    """min over `rounds` alternating runs (each: min of `reps` loops of n steps) of every
    program: a busy machine slows single runs, rarely all of them."""
    best = {k: 1e30 for k in exes}
    for _ in range(rounds):
        for k, exe in exes.items():
            best[k] = min(best[k], float(sh([exe, n, reps]).split()[0]))
    return best


# --------------------------------------------------------------------------
# QEMU instruction counts


def qemu_instructions(d: Path, name: str, precision: str, n1: int = 20, n2: int = 120) -> float:
    from support import qemu

    lit = (lambda v: float(v).hex()) if precision == "double" else (lambda v: float(np.float32(v)).hex() + "f")
    rows = ", ".join("{" + ", ".join(lit(0.4 * math.sin(0.013 * k + i) + 0.05) for i in range(nx(d, name))) + "}"
                     for k in range(n2))
    src = d / "steps.c"
    src.write_text(QEMU_STEPS.format(name=name, NAME=name.upper(), n=n2, table=rows))
    counts = []
    for n in (n1, n2):
        elf = qemu.cross_compile([src, d / f"{name}.c"], [d], d / f"steps{n}.elf",
                                 defines={"NSTEPS": str(n), f"{name.upper()}_NO_SIM": ""})
        counts.append(count_instructions(qemu.qemu_command(elf), d / f"fifo{n}"))
    return (counts[1] - counts[0]) / (n2 - n1)


def nx(d: Path, name: str) -> int:
    return int(re.search(rf"#define {name.upper()}_NX (\d+)", (d / f"{name}.h").read_text()).group(1))


def count_instructions(cmd: list[str], fifo: Path) -> int:
    if fifo.exists():
        fifo.unlink()
    os.mkfifo(fifo)
    p = subprocess.Popen([cmd[0], "-singlestep", "-d", "exec,nochain", "-D", str(fifo), *cmd[1:]],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    count = 0
    with open(fifo, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            count += chunk.count(b"\nTrace") + (chunk.startswith(b"Trace"))
    if p.wait() != 0:
        raise RuntimeError(f"qemu failed: {p.stderr.read().decode()[-2000:]}")
    return count


# --------------------------------------------------------------------------
# the integrator alone


def integrator_ns(tree: Path, work: Path, n: int, reps: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    work.mkdir(parents=True, exist_ok=True)
    found = json.loads(sh([sys.executable, "-c", INTEG, work], cwd=tree, env=env).strip())
    driver = (ROOT / "tests" / "support" / "c_integrator.py").read_text()
    drv = re.search(r'_DRIVER = r"""(.*?)"""', driver, re.S).group(1)
    (work / "timer.c").write_text(INTEG_TIMER)
    exes = {}
    for M in sorted(int(k) for k in found):
        tu = work / f"fi{M}_run.c"
        tu.write_text((work / f"fi{M}.c").read_text() + drv)
        for cc in ("gcc", "clang"):
            exe = work / f"fi{M}_{cc}"
            sh([cc, *STRICT, "-O2", "-Wno-missing-prototypes", tu, work / "timer.c", "-o", exe, "-lm"])
            exes[(M, cc)] = exe
    return exes


def add_latency(work: Path) -> float:
    src = work / "add.c"
    src.write_text(ADD_LATENCY)
    exe = work / "add"
    sh(["gcc", "-std=c99", "-O2", src, "-o", exe])
    return float(sh([exe, 20_000_000]).split()[0])


# --------------------------------------------------------------------------


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", default=OLD_DEFAULT, help=f"git revision of the old generator (default {OLD_DEFAULT})")
    ap.add_argument("--skip-qemu", action="store_true")
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    ap.add_argument("--keep", help="work folder to keep (default: a temporary one)")
    ap.add_argument("--only-integrator", action="store_true", help="the integrator table only")
    ap.add_argument("--smoke", action="store_true",
                    help="this tree against itself, paper_second_order only, no QEMU, a few hundred steps "
                         "(the tests run this)")
    args = ap.parse_args(argv)
    n_steps, reps = (200, 1) if args.smoke else (5_000, 3) if args.quick else (20_000, 5)
    specs = SPECS[:1] if args.smoke else SPECS
    work = Path(args.keep or tempfile.mkdtemp(prefix="fogen-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    trees = {"old": ROOT if args.smoke else generator_tree(args.old, work), "new": ROOT}
    try:
        if args.only_integrator:
            integrator_table(trees, work, n_steps, reps, 1 if args.smoke else 6)
        else:
            compare(trees, work, specs, n_steps, reps, args)
    finally:
        if trees["old"] != ROOT and not args.keep:
            sh(["git", "-C", ROOT, "worktree", "remove", "--force", trees["old"]])
        if args.keep:
            print(f"\nwork folder: {work}" + ("" if trees["old"] == ROOT else
                                              " (old generator: a git worktree; `git worktree remove` it when done)"))
        else:
            shutil.rmtree(work, ignore_errors=True)
    return 0


def compare(trees: dict[str, Path], work: Path, specs, n_steps: int, reps: int, args) -> None:
    """Every table but the integrator's, then the integrator's. A generator tree given twice
    (--smoke: this tree against itself) is emitted and compiled once."""
    print(f"old generator: {'this tree' if trees['old'] == ROOT else args.old} ({trees['old']}); "
          f"new: working tree {ROOT}")
    folder, info, objs = {}, {}, {}
    for gen, tree in trees.items():
        first = next(g for g in trees if trees[g] == tree)
        folder[gen] = work / first
        if first != gen:
            info[gen] = info[first]
            objs.update({(gen, spec, prec): objs[(first, spec, prec)] for spec in specs for prec in ("double", "float")})
            continue
        info[gen] = emit_all(tree, folder[gen], specs)
        for spec in specs:
            for prec in ("double", "float"):
                objs[(gen, spec, prec)] = objects(folder[gen] / spec / prec, info[gen][spec][prec]["name"])

    print("\n## Size (-D<NAME>_NO_SIM; .text includes read-only data; stack: own call tree, no libm)\n")
    print("| spec | precision | WORK_SIZE old → new | firmware object `make cortex-m4` .text old → new "
          "| host .text old → new |")
    print("| --- | --- | --- | --- | --- |")
    for spec in specs:
        for prec in ("double", "float"):
            o, n = objs[("old", spec, prec)], objs[("new", spec, prec)]
            wo, wn = info["old"][spec][prec]["work"], info["new"][spec][prec]["work"]
            print(f"| {spec} | {prec} | {wo} → {wn} | {o['make_cortex_m4_text']} → {n['make_cortex_m4_text']} "
                  f"({100 * (n['make_cortex_m4_text'] / o['make_cortex_m4_text'] - 1):+.0f} %) "
                  f"| {o['host']['text']} → {n['host']['text']} |")
    print("\nper public function, Cortex-M4F float and double, host double: .text [B] / stack [B], old → new")
    for spec in specs:
        name = info["new"][spec]["double"]["name"]
        fns = sorted(set(objs[("old", spec, "float")]["cm4"]["code"]) | set(objs[("new", spec, "float")]["cm4"]["code"]),
                     key=lambda f: (f not in objs[("new", spec, "float")]["cm4"]["code"], f))
        print(f"\n{spec}:")
        print(f"  {'function':<34} {'cm4 float':>22} {'cm4 double':>22} {'host double':>22}")
        for f in fns:
            cells = []
            for tgt, prec in (("cm4", "float"), ("cm4", "double"), ("host", "double")):
                def cell(gen):
                    o = objs[(gen, spec, prec)][tgt]
                    return f"{o['code'][f]}/{o['stack'][f]}" if f in o["code"] else "-"
                cells.append(f"{cell('old'):>9} → {cell('new'):<9}")
            print(f"  {f[len(name) + 1:]:<34} " + " ".join(f"{c:>22}" for c in cells))
        cl = f"{name}_control_law"
        o = objs[("old", spec, "float")]["cm4"]["code"][cl]
        n = objs[("new", spec, "float")]["cm4"]["code"][cl]
        print(f"  control_law .text on the M4F (float): {o} → {n} B ({100 * (n / o - 1):+.0f} %)")

    rounds = 1 if args.smoke else 3 if args.quick else 12
    print(f"\n## Host: ns per <name>_step (-O2, NO_SIM; min over {rounds} alternating runs of min of {reps} x "
          f"{n_steps} steps), ops per step\n")
    print("| spec | precision | gcc old | gcc new | new/old | clang old | clang new | new/old | ops old → new |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for spec in specs[:2]:
        for prec in ("double", "float"):
            exes = {(gen, cc): step_timer(folder[gen] / spec / prec, info[gen][spec][prec]["name"], cc)
                    for gen in ("old", "new") for cc in ("gcc", "clang")}
            t = min_ns(exes, n_steps, reps, rounds)
            print(f"| {spec} | {prec} | {t[('old', 'gcc')]:.1f} | {t[('new', 'gcc')]:.1f} "
                  f"| {t[('new', 'gcc')] / t[('old', 'gcc')]:.2f} | {t[('old', 'clang')]:.1f} | {t[('new', 'clang')]:.1f} "
                  f"| {t[('new', 'clang')] / t[('old', 'clang')]:.2f} "
                  f"| {info['old'][spec][prec]['ops_step']} → {info['new'][spec][prec]['ops_step']} |")

    if not (args.skip_qemu or args.smoke) and shutil.which("qemu-system-arm"):
        print("\n## Cortex-M4F (QEMU mps2-an386): instructions per <name>_step, steady state\n")
        print("| spec | precision | old | new | new/old | sampling rate at 168 MHz (1 instr/cycle) old → new |")
        print("| --- | --- | --- | --- | --- | --- |")
        for spec in specs[:2]:
            for prec in ("float", "double"):
                c = {gen: qemu_instructions(folder[gen] / spec / prec, info[gen][spec][prec]["name"], prec)
                     for gen in ("old", "new")}
                print(f"| {spec} | {prec} | {c['old']:.0f} | {c['new']:.0f} | {c['new'] / c['old']:.2f} "
                      f"| {CLOCK_HZ / c['old'] / 1e3:.1f} → {CLOCK_HZ / c['new'] / 1e3:.1f} kHz |")

    integrator_table(trees, work, n_steps, reps, 1 if args.smoke else 6)


def integrator_table(trees, work: Path, n_steps: int, reps: int, rounds: int = 6) -> None:
    print(f"\n## The integrator alone: ns per step, one component, -O2 (strict flags), min over {rounds} alternating "
          f"runs of min of {reps} x {n_steps}\n")
    built = {}
    for gen, tree in trees.items():          # a tree given twice (--smoke) is built once
        if tree not in built:
            built[tree] = integrator_ns(tree, work / f"integ-{gen}", n_steps, reps)
    t = min_ns({(tree, *key): exe for tree, exes in built.items() for key, exe in exes.items()}, n_steps, reps, rounds)
    res = {gen: {(M, cc): v for (tr, M, cc), v in t.items() if tr == tree} for gen, tree in trees.items()}
    t_add = min(add_latency(work) for _ in range(5))
    K = 4
    print(f"dependent double add: {t_add:.3f} ns (measured here)\n")
    print("| M | floor (M+K+1) adds | old gcc | old clang | new gcc | new clang | new gcc/clang | new gcc / floor |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for M in sorted({m for m, _ in res["new"]}):
        floor = (M + K + 1) * t_add
        o, n = res["old"], res["new"]
        print(f"| {M} | {floor:.1f} | {o.get((M, 'gcc'), float('nan')):.1f} | {o.get((M, 'clang'), float('nan')):.1f} "
              f"| {n[(M, 'gcc')]:.1f} | {n[(M, 'clang')]:.1f} | {n[(M, 'gcc')] / n[(M, 'clang')]:.2f} "
              f"| {n[(M, 'gcc')] / floor:.2f} |")


if __name__ == "__main__":
    sys.exit(main())

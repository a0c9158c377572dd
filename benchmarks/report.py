"""`make bench`: run the benchmarks and write their output into docs/benchmarks.md.

Numbers in the documentation are generated, never typed: this script runs each benchmark
below as its own process (so one's caches and imports do not time the next), keeps what it
prints (markdown tables and the notes under them) and writes docs/benchmarks.md with the
date, the commit, the machine (cores, load average before and after each benchmark) and the
command of every section, so a reader can rerun any one of them. Timing is relative within a
section (each benchmark measures its own baseline in the same run); the machines are shared,
so absolute times move with the load shown next to them.

    python benchmarks/report.py [--quick | --smoke] [--only NAME ...] [-o docs/benchmarks.md]

--quick: shorter settings (the file says so). --smoke: every benchmark's own --smoke (seconds
each), into a temporary file unless -o (the tests run this). --only NAME ...: run these and
replace their sections of an existing output file, keeping the others (each section says
when and how it was run). Progress on stderr.
Exit status: 0 when every benchmark ran, 1 when one failed (its stderr tail is written
into its section; the others still run).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Bench:
    name: str
    script: str
    args: tuple[str, ...]
    quick_args: tuple[str, ...]
    what: str


BENCHES = (
    Bench("codegen", "bench_codegen.py", (), ("--max-n", "5"),
          "derive + emit + host build of strict-feedback chains of order n, this tree against the generator "
          "before issue 21 item 4; operation counts against CasADi's cse"),
    Bench("integrator", "bench_integrator.py", ("--nmax", "1000000"), ("--nmax", "100000"),
          "the fixed-memory integrator on D^a y = -y against Mittag-Leffler, the full-memory reference "
          "and the ABM (memory, error, ns per step)"),
    Bench("kernel_modes", "kernel_modes.py", (), (),
          "modes of the kernel fit (issue 21 item 1) against the Braess-Hackbusch and the issue's estimates, and a "
          "free-node minimax probe of the best M exponentials (docs/figures/kernel_modes.png)"),
    Bench("differentiator", "bench_differentiator.py", ("--repeat", "3"), ("--repeat", "1"),
          "the on-target Caputo differentiator of a sampled reference (<name>_ref_step) against the exact "
          "derivative: error vs h, memory, time per sample"),
    Bench("closed_loop", "bench_closed_loop.py", (), ("--steps", "20000"),
          "the Chua-Hartley closed loop through the emitted C against the same loop in Python"),
    Bench("dr_on_target", "bench_dr_on_target.py", (), ("--t-end", "10"),
          "D^alpha r computed on the target from the samples of r, against the exact form, in the closed loop"),
    Bench("startup", "bench_startup.py", ("--runs", "5"), ("--runs", "3"),
          "whole-process start-up of fogen simulate and the cold integrator design"),
    Bench("fmu", "bench_fmu.py", ("--runs", "5"), ("--runs", "2"),
          "fogen fmu: export time (fresh compile, cached, cold process) against fogen.build, FMU sizes, and the "
          "goals of the FMU export (<= 2 s warm, <= 100 kB)"),
    Bench("sampled_run", "bench_sampled_run.py", (), ("--repeat", "3", "--cases", "5"),
          "one sampled run in process (issue 21 item 2): fogen/simulation/sampled.py against the per-chunk Python "
          "loop before it (tests/support/sampled_reference.py), per bundled example, warm and first run, and "
          "whether the two agree bit for bit"),
    Bench("sweep", "bench_sweep.py", ("--cases", "48", "--mc", "200"), ("--cases", "12", "--mc", "24",
                                                                         "--noop-tasks", "200"),
          "fogen sweep executors (process pool, Dask LocalCluster) on the sampled design: runs/s and overhead"),
    Bench("emitted", "bench_emitted.py", ("--old", "3f9313b", "--quick"), ("--old", "3f9313b", "--quick", "--skip-qemu"),
          "the emitted C of the generator before issue 21 (3f9313b) against this one: sizes, ns per step, and "
          "Cortex-M4F instructions per <name>_step under QEMU (issue 21 item 5)"),
    Bench("sampled_check_confusion", "sampled_check_confusion.py", (), ("--cases", "20", "--t-end", "10"),
          "the sampled-data check's verdict (fogen verify) against sampled runs of random cases: how often it "
          "says ok for a loop that diverges"),
)
SMOKE_ARGS = ("--smoke",)


def _load() -> str:
    try:
        return " / ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def _commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=30)
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "fogen", "templates"],
                               capture_output=True, text=True, timeout=30)
        return out.stdout.strip() + (" (with local changes)" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _gcc() -> str:
    try:
        return subprocess.run(["gcc", "--version"], capture_output=True, text=True, timeout=30).stdout.splitlines()[0]
    except (OSError, subprocess.SubprocessError, IndexError):
        return "gcc not found"


def run(bench: Bench, quick: bool, smoke: bool = False) -> tuple[list[str], bool]:
    args = SMOKE_ARGS if smoke else bench.quick_args if quick else bench.args
    cmd = [sys.executable, str(ROOT / "benchmarks" / bench.script), *args]
    shown = " ".join(["python", f"benchmarks/{bench.script}", *args])
    print(f"[bench] {bench.name}: {shown}", file=sys.stderr, flush=True)
    before, t0 = _load(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall, after = time.perf_counter() - t0, _load()
    ok = proc.returncode == 0
    lines = [f"## {bench.name}", "", bench.what + ".", "",
             f"`{shown}` — {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {_commit()}, {wall:.0f} s wall, "
             f"load average (1/5/15 min) {before} before, {after} after"
             + ("" if ok else f", **failed with exit status {proc.returncode}**") + ".", ""]
    # a benchmark's own headings sit below this file's section heading
    body = "\n".join("##" + line if line.startswith("#") else line for line in proc.stdout.strip("\n").splitlines())
    lines += [body, ""] if body else ["(no output)", ""]
    if not ok:
        lines += ["```", *proc.stderr.strip().splitlines()[-15:], "```", ""]
        print("\n".join(proc.stderr.strip().splitlines()[-15:]), file=sys.stderr)
    print(f"[bench] {bench.name}: {'done' if ok else 'FAILED'} in {wall:.0f} s", file=sys.stderr, flush=True)
    return lines, ok


def _sections(path: Path) -> dict[str, list[str]]:
    """The benchmark sections of an existing report (`## name` up to the next one)."""
    names = {b.name for b in BENCHES}
    out: dict[str, list[str]] = {}
    current = None
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return out
    for line in text.splitlines():
        if line.startswith("## ") and line[3:].strip() in names:
            current = line[3:].strip()
            out[current] = []
        if current is not None:
            out[current].append(line)
    return out


def _previous_run(path: Path) -> str:
    """"date ..., commit ..." of an existing report's own run."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError:
        return ""
    found = [line[2:] for line in lines if line.startswith(("- date: ", "- commit: "))][:2]
    return ", ".join(found)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="shorter settings")
    mode.add_argument("--smoke", action="store_true",
                      help="every benchmark's --smoke, into a temporary file unless -o (the tests run this)")
    ap.add_argument("--only", nargs="+", choices=[b.name for b in BENCHES], help="run only these")
    ap.add_argument("-o", "--output", type=Path, help="default docs/benchmarks.md")
    args = ap.parse_args(argv)
    if args.smoke and args.output is None:
        with tempfile.TemporaryDirectory(prefix="fogen-bench-report-") as tmp:
            return write_report(args, Path(tmp) / "benchmarks.md")
    return write_report(args, args.output or ROOT / "docs" / "benchmarks.md")


def write_report(args, output: Path) -> int:
    chosen = [b for b in BENCHES if not args.only or b.name in args.only]
    head = ["# Benchmarks", "",
            "Generated by `python benchmarks/report.py` (`make bench`); do not edit by hand. Timing lives "
            "here, never in the tests: each benchmark compares against a baseline measured in the same run, "
            "and the load average next to it says how busy the (shared) machine was.", "",
            f"- date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
            f"- commit: {_commit()}",
            f"- machine: {platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
            f"- python {platform.python_version()}, {_gcc()}"]
    if args.quick or args.smoke:
        head += ["", f"**{'Quick' if args.quick else 'Smoke'} settings** (`--{'quick' if args.quick else 'smoke'}`): "
                 "shorter runs than the defaults, not the numbers to quote."]
    sections = _sections(output) if args.only else {}
    failed = []
    for bench in chosen:
        lines, ok = run(bench, args.quick, args.smoke)
        sections[bench.name] = lines
        if not ok:
            failed.append(bench.name)
    if args.only:
        before = _previous_run(output)
        head += ["", f"Sections rerun on this date: {', '.join(b.name for b in chosen)} (`--only`); the others "
                 f"are kept from the previous run{f' ({before})' if before else ''}."]
    body = [line for b in BENCHES if b.name in sections for line in sections[b.name]]
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = output.with_suffix(".md.tmp")
    tmp.write_text("\n".join(head + [""] + body).rstrip("\n") + "\n", encoding="utf-8")
    tmp.replace(output)
    print(f"[bench] wrote {output}" + (f"; failed: {', '.join(failed)}" if failed else ""), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

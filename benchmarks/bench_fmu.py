"""FMU export (docs/fmu.md): time, size, and the goals of issue 20 (export of a spec in <= 2 s
warm, an FMU of <= 100 kB).

    python benchmarks/bench_fmu.py [--runs 5] [--smoke]

--smoke: one run of the first spec, FMI 2 only (the tests run it).

For paper_second_order_sampled and chua_hartley and each FMI version, in one process:
  build     fogen.build (derive + emit), warm: the baseline, measured in the same run
  fresh     the controller FMU with its binary compiled: build + the FMU's C and XML + gcc + zip
            (the sources salted with a comment, so the compile cache misses)
  export    fogen.export_fmu of the controller, warm: the caches (integrator schemes, the
            differentiator, CasADi, the compiled binary) filled by an untimed export
  +plant    the same with --plant (two FMUs)
  cold      `fogen fmu SPEC -o DIR` as a whole process (imports, first emission)
medians of --runs; the sizes of the .fmu files and of the controller's binary.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SPECS = ("examples/paper_second_order_sampled.yaml", "examples/chua_hartley.yaml")
GOAL_SECONDS = 2.0
GOAL_BYTES = 100 * 1024


def median_time(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def cold_cli(spec: str, fmi: int, out: Path, runs: int) -> float:
    def once():
        subprocess.run([sys.executable, "-m", "fogen", "fmu", spec, "-o", str(out), "--fmi", str(fmi), "-q"],
                       cwd=ROOT, check=True, capture_output=True)
    return median_time(once, runs)


def fresh_export(path: str, fmi: int, salt: list[int]) -> None:
    """build + render + compile (a cache miss) + zip of the controller FMU."""
    import dataclasses

    import fogen
    from fogen.fmu.export import interfaces
    from fogen.fmu.package import archive, compile_binary
    from fogen.fmu.sources import render

    b = fogen.build(path)
    (fmu,) = interfaces(b.derivation, b.code, fmi)
    files = render(fmu, b.code)
    salt[0] += 1
    glue = f"{fmu.identifier}_fmi{fmi}.c"
    files = dataclasses.replace(files, sources={**files.sources, glue: files.sources[glue]
                                                + f"/* bench run {salt[0]} {time.time()} */\n"})
    archive(files, fmi, compile_binary(files))


def main(argv: list[str] | None = None) -> int:
    import fogen

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--smoke", action="store_true", help="one run of the first spec, FMI 2 (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.runs = 1
    rows = []
    with tempfile.TemporaryDirectory(prefix="fogen-bench-fmu-") as tmp:
        for spec in SPECS[:1] if args.smoke else SPECS:
            path = str(ROOT / spec)
            for fmi in (2,) if args.smoke else (2, 3):
                out = Path(tmp, f"{Path(spec).stem}-{fmi}")
                fogen.export_fmu(path, out, fmi=fmi, plant=True)          # untimed: fills the caches
                build = median_time(lambda: fogen.build(path), args.runs)
                salt = [0]
                fresh = median_time(lambda: fresh_export(path, fmi, salt), args.runs)
                export = median_time(lambda: fogen.export_fmu(path, out, fmi=fmi), args.runs)
                both = median_time(lambda: fogen.export_fmu(path, out, fmi=fmi, plant=True), args.runs)
                written = fogen.export_fmu(path, out, fmi=fmi, plant=True)
                cold = cold_cli(path, fmi, Path(tmp, "cli"), max(1, args.runs // 2))
                ctrl, plant = written
                with zipfile.ZipFile(ctrl.path) as zf:
                    binary = next(i.file_size for i in zf.infolist() if i.filename.startswith("binaries/"))
                rows.append((Path(spec).stem, fmi, build, fresh, export, both, cold, ctrl.size, plant.size, binary))
    print(f"Medians of {args.runs} runs (cold: {max(1, args.runs // 2)}); goals: export <= {GOAL_SECONDS:g} s "
          f"warm (both columns), FMU <= {GOAL_BYTES // 1024} kB.")
    print()
    print("| spec | FMI | build s (baseline) | fresh s | fresh / build | export s | +plant s | cold CLI s | "
          "controller .fmu kB | plant .fmu kB | binary kB | <= 2 s (fresh / export) | <= 100 kB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")

    def met(ok: bool) -> str:
        return "met" if ok else "MISSED"

    for name, fmi, build, fresh, export, both, cold, csize, psize, binary in rows:
        print(f"| {name} | {fmi} | {build:.2f} | {fresh:.2f} | {fresh / build:.2f} | {export:.2f} | {both:.2f} | "
              f"{cold:.2f} | {csize / 1024:.1f} | {psize / 1024:.1f} | {binary / 1024:.1f} | "
              f"{met(fresh <= GOAL_SECONDS)} / {met(export <= GOAL_SECONDS)} | "
              f"{met(max(csize, psize) <= GOAL_BYTES)} |")
    print()
    print("fresh: the controller FMU with its binary compiled (gcc -O2, one process per C file); export: "
          "fogen.export_fmu with the binary from the compile cache; cold CLI: `fogen fmu` as a new process "
          "(its emission designs the on-target differentiator again: not cached on disk).")
    return 0


if __name__ == "__main__":
    sys.exit(main())

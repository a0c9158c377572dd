"""Whole-process start-up cost of `fogen simulate` and the cold scheme design.

    python benchmarks/bench_startup.py [--runs 7] [--before DIR] [--smoke]

(a) cold design: a fresh process with an empty FOGEN_CACHE designs the
    integrator scheme `fogen simulate examples/chua_hartley.yaml --t-end 1000`
    needs (the design alone is timed, not the imports);
(b) warm run: `fogen simulate examples/chua_hartley.yaml --t-end 1000
    --no-plots` as a whole process, after one untimed run has filled the
    caches (scheme and compiled C); in this tree also with `--format npz`
    (the table as numpy's exact doubles instead of CSV text), and the
    imports alone (a process importing what simulate imports, doing nothing).
Medians of --runs runs. --before DIR times another source tree the same way
(e.g. `git archive <commit> | tar -x -C DIR`), in the same session, so the
ratio is meaningful on a loaded machine. --smoke: one run of each, `--t-end 1` (the tests run it).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = "examples/chua_hartley.yaml"
T_END = "1000"

DESIGN = """
import time
from fogen.frontend.spec import load_spec, simulation_overrides
from fogen.design.model import build_model
from fogen.fractional.fixed_memory import design_scheme
import scipy.linalg        # imported before the clock in both trees (this tree imports it lazily)
m = build_model(simulation_overrides(load_spec({spec!r}), t_end={t_end}))
t0, c0 = time.perf_counter(), time.process_time()
design_scheme(m.alpha, m.h, m.horizon, m.tol, graded_startup=True)
print(time.perf_counter() - t0, time.process_time() - c0)
"""


def env_for(source: Path, cache: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(source), "FOGEN_CACHE": str(cache)}


def cold_design(source: Path, runs: int, t_end: str = T_END) -> tuple[list[float], list[float]]:
    """(wall, CPU of all threads) of the design in a fresh process with an empty cache."""
    wall, cpu = [], []
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="fogen-bench-") as cache:
            proc = subprocess.run([sys.executable, "-c", DESIGN.format(spec=SPEC, t_end=t_end)], cwd=source, env=env_for(source, Path(cache)),
                                  capture_output=True, text=True, check=True)
            w, c = proc.stdout.split()[-2:]
            wall.append(float(w))
            cpu.append(float(c))
    return wall, cpu


IMPORTS = "import fogen.cli.commands, fogen.frontend.spec, fogen.simulation.simulate, fogen.codegen.pipeline"


def warm_simulate(source: Path, runs: int, t_end: str = T_END, extra: tuple[str, ...] = ()) -> list[float]:
    with tempfile.TemporaryDirectory(prefix="fogen-bench-") as tmp:
        cmd = [sys.executable, "-m", "fogen.cli", "simulate", SPEC, "--t-end", t_end, "--no-plots",
               "-o", str(Path(tmp) / "out"), *extra]
        env = env_for(source, Path(tmp) / "cache")
        subprocess.run(cmd, cwd=source, env=env, capture_output=True, check=True)      # fill the caches
        out = []
        for _ in range(runs):
            t0 = time.perf_counter()
            subprocess.run(cmd, cwd=source, env=env, capture_output=True, check=True)
            out.append(time.perf_counter() - t0)
    return out


def imports_only(source: Path, runs: int) -> list[float]:
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", IMPORTS], cwd=source, env=env_for(source, Path(tempfile.gettempdir())),
                       capture_output=True, check=True)
        out.append(time.perf_counter() - t0)
    return out


def report(label: str, values: list[float]) -> float:
    med = statistics.median(values)
    print(f"  {label:<38} median {med:7.3f} s   runs: {' '.join(f'{v:.3f}' for v in values)}")
    return med


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--before", type=Path, help="another source tree to time the same way")
    ap.add_argument("--smoke", action="store_true", help="one run of each, --t-end 1 (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.runs = 1
    t_end = "1" if args.smoke else T_END
    trees = [("this tree", ROOT)] + ([("before", args.before.resolve())] if args.before else [])
    medians = {}
    for label, source in trees:
        print(f"{label}: {source}")
        wall, cpu = cold_design(source, args.runs, t_end)
        medians[label] = (report("cold design, wall (design only)", wall),
                          report(f"warm simulate --t-end {t_end} (process)", warm_simulate(source, args.runs, t_end)))
        report("cold design, CPU of all threads", cpu)
        if source == ROOT:
            report(f"warm simulate --t-end {t_end} --format npz", warm_simulate(source, args.runs, t_end,
                                                                               ("--format", "npz")))
            report("imports of simulate alone (process)", imports_only(source, args.runs))
    if args.before:
        (d1, s1), (d0, s0) = medians["this tree"], medians["before"]
        print(f"ratios before/this tree: cold design {d0 / d1:.1f}x, warm simulate {s0 / s1:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())

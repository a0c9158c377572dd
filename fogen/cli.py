"""The `fogen` command line.

    fogen build SPEC [-o DIR] [--precision double|float]
    fogen verify SPEC [--points N] [--seed S]
    fogen show SPEC [--latex]
    fogen paper [-o DIR] [--quick]
    fogen simulate SPEC [-o DIR] [--uncontrolled] [--t-end T] [-h H] [--robust sg|sign|atan10]
                   [--mode sampled|joint] [--substeps M]

Every user error is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fogen.core.errors import FogenError


def _stage(msg: str, quiet: bool = False):
    """Context manager printing `msg ... done in X s` on stderr."""

    class _Timer:
        def __enter__(self):
            self.t0 = time.perf_counter()
            if not quiet:
                print(f"fogen: {msg} ...", end="", file=sys.stderr, flush=True)
            return self

        def __exit__(self, exc_type, *_):
            if not quiet:
                print(f" {'done' if exc_type is None else 'failed'} in "
                      f"{time.perf_counter() - self.t0:.2f} s", file=sys.stderr)
            return False

    return _Timer()


def _load(spec_path: str):
    """The validated spec; its warnings go to stderr."""
    from fogen.frontend.spec import load_spec

    spec = load_spec(spec_path)
    for w in spec.warnings:
        print(f"fogen: warning: {w}", file=sys.stderr)
    return spec


def load_and_derive(spec_path: str, quiet: bool = False):
    from fogen.design.derive import derive
    from fogen.design.model import build_model

    spec = _load(spec_path)
    with _stage(f"deriving the controller for {spec.name} (n = {spec.n})", quiet):
        ctrl = derive(build_model(spec))
    return spec, ctrl


def cmd_build(args) -> int:
    from fogen.design.derive import derive
    from fogen.codegen.emit import build_hash, emit, stamp_matches, write
    from fogen.design.model import build_model

    spec = _load(args.spec)
    precision = args.precision or spec.precision
    out_dir = Path(args.output) if args.output else Path("generated") / spec.name
    model = build_model(spec)
    stamp = build_hash(model, precision, args.history or precision)
    if stamp_matches(out_dir, spec.name, stamp) and not args.report and not args.force:
        print(f"{out_dir}: up to date (build {stamp[:12]}; nothing derived or written)")
        return 0
    with _stage(f"deriving the controller for {spec.name} (n = {spec.n})"):
        ctrl = derive(model)
    with _stage(f"emitting C ({precision})"):
        code = emit(ctrl, precision, args.history)
    if ctrl.model.h is None:
        print(f"fogen: warning: {args.spec}: no sampling period (integrator.h or simulation.h): "
              "the controller step and the simulation driver are not emitted", file=sys.stderr)
    changed = write(code, out_dir)
    if not changed:
        print(f"{out_dir}: up to date (build {code.build_hash[:12]})")
    for path in changed:
        print(f"wrote {path}")
    print(f"{'function':<14} {'tree ops':>10} {'graph ops':>10} {'after cse':>10} {'work':>6}")
    for f in code.functions:
        print(f"{f.name:<14} {f.ops_tree:>10} {f.ops_graph:>10} {f.ops:>10} {f.work_size:>6}")
    print("tree ops: formulas written out without sharing; graph ops: the derivation's DAG; "
          "after cse: emitted (casadi.cse)")
    if args.report:
        import tempfile

        from fogen.checks.report import build_report, format_report

        with _stage("compiling for the size report (host and Cortex-M4F, double and float)"):
            with tempfile.TemporaryDirectory(prefix="fogen-report-") as tmp:
                report = build_report(ctrl, Path(tmp), precisions=(precision, _other(precision)))
        print(format_report(report))
    return 0


def _other(precision: str) -> str:
    return "float" if precision == "double" else "double"


def cmd_verify(args) -> int:
    from fogen.codegen.emit import emit
    from fogen.checks.verify import verify

    spec, ctrl = load_and_derive(args.spec)
    code = emit(ctrl, args.precision or spec.precision)
    with _stage(f"checking at {args.points} random points (seed {args.seed})"):
        report = verify(ctrl, code, points=args.points, seed=args.seed)
    for check in report.checks:
        print(check.line())
    print(f"{spec.name}: {'all checks passed' if report.passed else 'VERIFICATION FAILED'}")
    return 0 if report.passed else 1


def cmd_simulate(args) -> int:
    from fogen.codegen.emit import emit
    from fogen.design.derive import derive
    from fogen.design.model import build_model
    from fogen.frontend.spec import simulation_overrides
    from fogen.simulation.simulate import plot, simulate, write_csv

    # the options go through the spec's own validation (same checks and messages as YAML values)
    spec = simulation_overrides(_load(args.spec), t_end=args.t_end, h=args.h, robust=args.robust)
    with _stage(f"deriving the controller for {spec.name} (n = {spec.n})"):
        ctrl = derive(build_model(spec))
    with _stage(f"emitting C ({args.precision or spec.precision})"):
        code = emit(ctrl, args.precision or spec.precision, substeps=args.substeps)
    result = simulate(ctrl, code, uncontrolled=args.uncontrolled, mode=args.mode)
    out_dir = Path(args.output) if args.output else Path("out") / spec.name
    tag = "_uncontrolled" if args.uncontrolled else (f"_{args.robust}" if args.robust else "")
    csv_path = write_csv(result, out_dir / f"{spec.name}{tag}.csv")
    print(f"wrote {csv_path} ({len(result.data)} rows; {result.dr_method})")
    for note in result.notes:
        print(f"fogen: note: {note}", file=sys.stderr)
    if not args.no_plots:
        for path in plot(result, out_dir, suffix=tag):
            print(f"wrote {path}")
    print(result.summary())
    return 3 if result.stopped else 0


def cmd_paper(args) -> int:
    from fogen.study.paper import run_study

    study = run_study(out_dir=Path(args.output), quick=args.quick)
    print(f"wrote {Path(args.output) / 'README.md'}")
    return 0 if study.ok else 1


def cmd_show(args) -> int:
    from fogen.design.show import render_latex, render_text

    _spec, ctrl = load_and_derive(args.spec, quiet=True)
    sys.stdout.write(render_latex(ctrl) if args.latex else render_text(ctrl))
    return 0


def make_parser() -> argparse.ArgumentParser:
    from fogen import __version__

    p = argparse.ArgumentParser(prog="fogen", description=(
        "Adaptive backstepping controllers for fractional-order strict-feedback "
        "systems (Li, Wen, Zou), generated as C from a YAML plant spec."))
    p.add_argument("--version", action="version", version=f"fogen {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    b = sub.add_parser("build", help="derive the controller and write C to generated/<name>/")
    b.add_argument("spec", help="plant spec (YAML)")
    b.add_argument("-o", "--output", help="output folder (default generated/<name>)")
    b.add_argument("--precision", choices=("double", "float"), help="scalar type (default: the spec's, else double)")
    b.add_argument("--history", choices=("double", "float"),
                   help="type of the integrator history (default: the scalar type; see docs/integrator.md)")
    b.add_argument("--force", action="store_true",
                   help="derive and write even when the output's build stamp matches")
    b.add_argument("--report", action="store_true",
                   help="also print .text/.data/.bss, stack and memory for host and Cortex-M4F, double and float")
    b.set_defaults(func=cmd_build)

    v = sub.add_parser("verify", help="check partials, emitted C and the design identity")
    v.add_argument("spec")
    v.add_argument("--points", type=int, default=100, help="random points per check (default 100)")
    v.add_argument("--seed", type=int, default=1)
    v.add_argument("--precision", choices=("double", "float"))
    v.set_defaults(func=cmd_verify)

    m = sub.add_parser("simulate", add_help=False, help="run the closed loop through the emitted C; CSV and plots")
    m.add_argument("--help", action="help", help="show this help message and exit")
    m.add_argument("spec")
    m.add_argument("-o", "--output", help="output folder (default out/<name>)")
    m.add_argument("--uncontrolled", action="store_true", help="u = 0 (the plant alone)")
    m.add_argument("--t-end", type=float, help="horizon [s] (default: the spec's)")
    m.add_argument("-h", type=float, help="integration step [s] (default: the spec's)")
    m.add_argument("--robust", choices=("sg", "sign", "atan10"),
                   help="robust-term variant replacing sg(z_n, eps) in u and the D_hat law")
    m.add_argument("--precision", choices=("double", "float"))
    m.add_argument("--no-plots", action="store_true", help="write the CSV only")
    m.add_argument("--mode", choices=("sampled", "joint"), default="sampled",
                   help="sampled: the shipped step with u held, plant on h/substeps (default); "
                        "joint: plant and controller integrated together")
    m.add_argument("--substeps", type=int, help="plant nodes per sample in sampled mode (default 10)")
    m.set_defaults(func=cmd_simulate)

    pp = sub.add_parser("paper", help="reproduce the paper's simulation study into docs/paper/")
    pp.add_argument("-o", "--output", default="docs/paper", help="output folder (default docs/paper)")
    pp.add_argument("--quick", action="store_true", help="short horizons (a smoke test, not the study)")
    pp.set_defaults(func=cmd_paper)

    s = sub.add_parser("show", help="print the derived design")
    s.add_argument("spec")
    s.add_argument("--latex", action="store_true", help="print as a LaTeX align* block")
    s.set_defaults(func=cmd_show)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except FogenError as exc:
        print(f"fogen: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("fogen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

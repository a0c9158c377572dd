"""The `fogen` command line.

    fogen build SPEC [-o DIR] [--precision double|float]
    fogen verify SPEC [--points N] [--seed S]
    fogen show SPEC [--latex]

Every user error is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .errors import FogenError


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


def load_and_derive(spec_path: str, quiet: bool = False):
    from .derive import derive
    from .model import build_model
    from .spec import load_spec

    spec = load_spec(spec_path)
    for w in spec.warnings:
        print(f"fogen: warning: {w}", file=sys.stderr)
    with _stage(f"deriving the controller for {spec.name} (n = {spec.n})", quiet):
        ctrl = derive(build_model(spec))
    return spec, ctrl


def cmd_build(args) -> int:
    from .emit import emit, write

    spec, ctrl = load_and_derive(args.spec)
    precision = args.precision or spec.precision
    out_dir = Path(args.output) if args.output else Path("generated") / spec.name
    with _stage(f"emitting C ({precision})"):
        code = emit(ctrl, precision)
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
    return 0


def cmd_verify(args) -> int:
    from .emit import emit
    from .verify import verify

    spec, ctrl = load_and_derive(args.spec)
    code = emit(ctrl, args.precision or spec.precision)
    with _stage(f"checking at {args.points} random points (seed {args.seed})"):
        report = verify(ctrl, code, points=args.points, seed=args.seed)
    for check in report.checks:
        print(check.line())
    print(f"{spec.name}: {'all checks passed' if report.passed else 'VERIFICATION FAILED'}")
    return 0 if report.passed else 1


def cmd_show(args) -> int:
    from .show import render_latex, render_text

    _spec, ctrl = load_and_derive(args.spec, quiet=True)
    sys.stdout.write(render_latex(ctrl) if args.latex else render_text(ctrl))
    return 0


def make_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(prog="fogen", description=(
        "Adaptive backstepping controllers for fractional-order strict-feedback "
        "systems (Li, Wen, Zou), generated as C from a YAML plant spec."))
    p.add_argument("--version", action="version", version=f"fogen {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    b = sub.add_parser("build", help="derive the controller and write C to generated/<name>/")
    b.add_argument("spec", help="plant spec (YAML)")
    b.add_argument("-o", "--output", help="output folder (default generated/<name>)")
    b.add_argument("--precision", choices=("double", "float"), help="scalar type (default: the spec's, else double)")
    b.set_defaults(func=cmd_build)

    v = sub.add_parser("verify", help="check partials, emitted C and the design identity")
    v.add_argument("spec")
    v.add_argument("--points", type=int, default=100, help="random points per check (default 100)")
    v.add_argument("--seed", type=int, default=1)
    v.add_argument("--precision", choices=("double", "float"))
    v.set_defaults(func=cmd_verify)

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

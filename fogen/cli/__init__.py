"""The `fogen` command line.

    fogen build SPEC [-o DIR] [--precision double|float] [--history double|float] [--runtime-gains]
                [--force] [--report]
    fogen verify SPEC [--points N] [--seed S] [--precision double|float] [--runtime-gains] [--strict]
    fogen show SPEC [--latex]
    fogen simulate SPEC [-o DIR] [--mode sampled|joint] [--solver pece|implicit|implicit-trapezoid]
                   [--substeps M] [--log samples|nodes] [--dr exact|on-target] [--uncontrolled]
                   [--t-end T] [--step H] [--noise STD] [--noise-seed S]
                   [--robust sg|sign|atan10]
                   [--precision double|float] [--no-plots] [--format csv|npz|parquet]
    fogen fmu SPEC -o DIR [--fmi 2|3] [--precision double|float] [--plant] [--dr exact|on-target]
              [--runtime-gains] [--force]
    fogen paper [-o DIR] [--quick] [--deployable | --real-plant]
    fogen examples [NAME]
    fogen sweep SPEC --over SWEEP.yaml -o DIR [--workers N | --dask-local N | --scheduler ADDR] [--resume]
    fogen tune SPEC --space SPACE.yaml --trials N -o DIR [--workers N | --dask-local N | --scheduler ADDR]

Common options: -h/--help, -q/--quiet (no progress), --json (build, verify,
simulate, fmu: one JSON object on stdout, nothing else there), --debug (tracebacks).
Progress, warnings and errors go to stderr; an error is one line.

Every option that sets a spec value (--precision, --t-end, --step, --robust)
goes through the spec's own reader (fogen.frontend.spec.with_overrides /
simulation_overrides): the same checks and messages as the value in the YAML.
Output folders are checked before any work.
"""

from __future__ import annotations

import json
import math
import sys
import traceback

from fogen.core.errors import EXIT_INTERNAL, FogenError, one_line

from fogen.cli.commands import Ui
from fogen.cli.parser import make_parser

__all__ = ["main", "make_parser"]


def main(argv: list[str] | None = None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    ui = Ui(quiet=args.quiet, as_json=getattr(args, "json", False))
    try:
        code = args.func(args, ui)
    except FogenError as exc:
        if args.debug:
            traceback.print_exc()
            if getattr(exc, "detail", ""):
                print(exc.detail, file=sys.stderr)
        print(f"fogen: error: {one_line(exc)}", file=sys.stderr)
        code = exc.exit_code
        ui.summary.update(status="error", error=one_line(exc))
    except KeyboardInterrupt:
        print("fogen: interrupted", file=sys.stderr)
        code = 130
        ui.summary.update(status="interrupted")
    except Exception as exc:  # a bug in fogen: one line, the traceback on request
        if args.debug:
            traceback.print_exc()
        print(f"fogen: internal error: {type(exc).__name__}: {one_line(exc, 300)}"
              + ("" if args.debug else " (run with --debug for the traceback)"), file=sys.stderr)
        code = EXIT_INTERNAL
        ui.summary.update(status="internal error", error=f"{type(exc).__name__}: {one_line(exc, 300)}")
    if ui.as_json:
        ui.summary.setdefault("command", args.command)
        ui.summary["exit_code"] = code
        print(json.dumps(_json_safe(ui.summary), default=str, allow_nan=False))
    return code


def _json_safe(value):
    """Strict JSON: a non-finite float becomes null (a number is a number or null, never a string)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if hasattr(value, "item") and callable(value.item):      # numpy scalars
        return _json_safe(value.item())
    return value

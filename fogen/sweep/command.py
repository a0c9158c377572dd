"""The `fogen sweep` and `fogen tune` commands (fogen/cli/commands.py calls these lazily)."""

from __future__ import annotations

import sys

from fogen.core.errors import FogenError
from fogen.core.files import check_output_dir

#: the `sweep` extra (pyproject.toml), as import names
EXTRA_MODULES = ("dask", "distributed", "optuna", "pyarrow")


def _require(*modules: str) -> None:
    """The modules this command needs; when one is missing, name every missing module of
    the extra (one pip install fixes them all)."""
    import importlib.util

    def missing(names):
        return [m for m in names if importlib.util.find_spec(m) is None]

    if missing(modules):
        raise FogenError(f"fogen sweep/tune need the `sweep` extra: pip install 'fogen[sweep]'; missing: "
                         f"{', '.join(missing(EXTRA_MODULES))}")


def _executor(args):
    from fogen.sweep.executors import make_executor

    if args.dask_local is not None or args.scheduler is not None:
        _require("dask", "distributed")
    return make_executor(workers=args.workers, dask_local=args.dask_local, scheduler=args.scheduler)


def _spec(path: str):
    from fogen.design.model import build_model
    from fogen.frontend.spec import load_spec

    spec = load_spec(path)
    build_model(spec)             # the modifications' rules refuse the spec now, not in every case
    for w in spec.warnings:
        print(f"fogen: warning: {w}", file=sys.stderr)
    if spec.simulation is None:
        raise FogenError(f"{path}: no `simulation` section: a sweep needs theta, x0, t_end and h")
    return spec


def cmd_sweep(args) -> int:
    _require("pyarrow")
    from fogen.sweep.config import load_sweep
    from fogen.sweep.run import run_sweep

    check_output_dir(args.output)
    spec = _spec(args.spec)
    config = load_sweep(args.over, spec)                  # bad input fails before any worker starts
    if args.chunk < 1:
        raise FogenError(f"--chunk must be >= 1, got {args.chunk}")
    with _executor(args) as executor:
        outcome = run_sweep(args.spec, config, args.output, executor, resume=args.resume, csv=args.csv,
                            plots=not args.no_plots, chunk=args.chunk)
    for path in outcome.written:
        if path.suffix != ".png":
            print(f"wrote {path}")
    pngs = [p for p in outcome.written if p.suffix == ".png"]
    if pngs:
        print(f"wrote {len(pngs)} plots into {pngs[0].parent}")
    return 1 if outcome.count("error") else 0


def cmd_tune(args) -> int:
    _require("optuna")
    from fogen.sweep.config import load_space
    from fogen.sweep.tune import run_tune

    check_output_dir(args.output)
    spec = _spec(args.spec)
    space = load_space(args.space, spec)
    if args.trials < 1:
        raise FogenError(f"--trials must be >= 1, got {args.trials}")
    with _executor(args) as executor:
        outcome = run_tune(args.spec, space, args.trials, args.output, executor, plots=not args.no_plots)
    for path in outcome.written:
        print(f"wrote {path}")
    return 0


def add_executor_options(parser) -> None:
    """--workers N | --dask-local N | --scheduler tcp://HOST:PORT."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--workers", type=int, metavar="N",
                       help="local process pool of N workers (the default, N = the CPUs available)")
    group.add_argument("--dask-local", type=int, metavar="N",
                       help="a dask.distributed LocalCluster of N worker processes on 127.0.0.1")
    group.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask cluster's scheduler")

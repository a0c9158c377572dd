"""The `fogen` command line.

    fogen build SPEC [-o DIR] [--precision double|float] [--history double|float] [--runtime-gains]
                [--force] [--report]
    fogen verify SPEC [--points N] [--seed S] [--precision double|float] [--runtime-gains] [--strict]
    fogen show SPEC [--latex]
    fogen simulate SPEC [-o DIR] [--mode sampled|joint] [--solver pece|implicit|implicit-trapezoid]
                   [--substeps M] [--log samples|nodes] [--dr exact|on-target] [--uncontrolled]
                   [--t-end T] [--step H] [--noise STD] [--noise-seed S]
                   [--robust sg|sign|atan10]
                   [--precision double|float] [--no-plots]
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

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
import traceback
from pathlib import Path

from fogen.core.errors import (
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_INTERNAL,
    EXIT_OK,
    EXIT_VERIFY_FAILED,
    FogenError,
    echo,
    one_line,
)
from fogen.core.files import check_output_dir

EXIT_CODES = f"""exit status:
  {EXIT_OK}  ok
  {EXIT_VERIFY_FAILED}  verification failed (verify; build's self-check)
  {EXIT_BAD_INPUT}  bad input: spec, option or output path (one line on stderr, nothing written)
  {EXIT_DIVERGED}  simulation diverged, or its controller step refused samples (simulate)
  {EXIT_INTERNAL}  internal error (one line; run with --debug for the traceback)"""


class _Ui:
    """Where output goes: progress and warnings on stderr (progress silenced by
    -q), results on stdout, or with --json only one summary object there."""

    def __init__(self, quiet: bool = False, as_json: bool = False):
        self.quiet = quiet
        self.as_json = as_json
        self.summary: dict = {}

    def progress(self, msg: str, end: str = "\n") -> None:
        if not self.quiet:
            print(msg, end=end, file=sys.stderr, flush=True)

    def warn(self, msg: str) -> None:
        print(f"fogen: warning: {one_line(msg)}", file=sys.stderr)
        self.summary.setdefault("warnings", []).append(one_line(msg))

    def note(self, msg: str) -> None:
        if not self.quiet:
            print(f"fogen: note: {one_line(msg)}", file=sys.stderr)
        self.summary.setdefault("notes", []).append(one_line(msg))

    def result(self, line: str) -> None:
        if not self.as_json:
            print(line)

    def stage(self, msg: str):
        """Context manager printing `fogen: msg ... done in X s` on stderr."""
        ui = self

        class _Timer:
            def __enter__(self):
                self.t0 = time.perf_counter()
                ui.progress(f"fogen: {msg} ...", end="")
                return self

            def __exit__(self, exc_type, *_):
                ui.progress(f" {'done' if exc_type is None else 'failed'} in {time.perf_counter() - self.t0:.2f} s")
                return False

        return _Timer()


# --- spec, options and output paths (checked before any work) ---------------------------

def _load(ui: _Ui, spec_path: str, precision: str | None = None, runtime_gains: bool = False):
    """The validated spec and the build's precision; warnings go to stderr.

    --precision is checked by the spec's reader as if the YAML said it (constants
    in range, G_MIN of that precision), but the spec itself (and its hash in the
    banner) stays the file's: the precision is an option of the build. So is
    --runtime-gains (= design.runtime_gains: true)."""
    from fogen.frontend.spec import load_spec, with_overrides

    spec = load_spec(spec_path)
    if runtime_gains and not spec.design.runtime_gains:
        spec = dataclasses.replace(spec, design=dataclasses.replace(spec.design, runtime_gains=True))
    checked = spec
    if precision and precision != spec.precision:
        checked = with_overrides(spec, {"precision": precision}, "option", {"precision": "option --precision"})
    for w in checked.warnings:
        ui.warn(w)
    return spec, precision or spec.precision


def _precision_override(args) -> tuple[dict, dict]:
    if getattr(args, "precision", None):
        return {"precision": args.precision}, {"precision": "option --precision"}
    return {}, {}


def _derive(ui: _Ui, spec, model=None):
    from fogen.design.derive import derive
    from fogen.design.model import build_model

    with ui.stage(f"deriving the controller for {spec.name} (n = {spec.n})"):
        return derive(model if model is not None else build_model(spec))


# --- commands -----------------------------------------------------------------------------

def cmd_build(args, ui: _Ui) -> int:
    from fogen.checks.self_check import self_check
    from fogen.codegen.emit import build_hash, emit, stamp_matches
    from fogen.codegen.output import write
    from fogen.design.model import build_model

    spec, precision = _load(ui, args.spec, args.precision, args.runtime_gains)
    history = args.history or precision
    default_dir = Path("generated") / spec.name
    if args.check:
        out_dir = Path(args.output) if args.output else default_dir
    else:
        out_dir = check_output_dir(args.output if args.output else default_dir)
    model = build_model(spec)
    stamp = build_hash(model, precision, history)
    ui.summary.update(command="build", name=spec.name, output=str(out_dir), precision=precision, history=history,
                      runtime_gains=spec.design.runtime_gains)
    if args.check:
        return _check_build(ui, spec, model, out_dir, stamp, precision, args.history)
    if stamp_matches(out_dir, spec.name, stamp) and not args.report and not args.force:
        ui.result(f"{out_dir}: up to date (build {stamp[:12]}; nothing derived or written)")
        ui.summary.update(status="ok", build_hash=stamp, up_to_date=True, written=[])
        return EXIT_OK
    ctrl = _derive(ui, spec, model)
    check = self_check(ctrl)
    ui.summary["self_check"] = dict(passed=check.passed, comparisons=check.comparisons, points=check.points,
                                    worst=check.worst)
    if not check.passed:
        raise _VerificationFailed(check.line())
    ui.progress(f"fogen: {check.line()}")
    with ui.stage(f"emitting C ({precision})"):
        code = emit(ctrl, precision, args.history)
    if ctrl.model.h is None:
        ui.warn(f"{args.spec}: no sampling period (integrator.h or simulation.h): "
                "the controller step and the simulation driver are not emitted")
    changed = write(code, out_dir, force=args.force)
    if not changed:
        ui.result(f"{out_dir}: up to date (build {code.build_hash[:12]})")
    for path in changed:
        ui.result(f"wrote {path}")
    ui.result(f"{'function':<14} {'tree ops':>10} {'graph ops':>10} {'after cse':>10} {'work':>6}")
    for f in code.functions:
        ui.result(f"{f.name:<14} {f.ops_tree:>10} {f.ops_graph:>10} {f.ops:>10} {f.work_size:>6}")
    ui.result("tree ops: formulas written out without sharing; graph ops: the derivation's DAG; "
              "after cse: emitted (casadi.cse)")
    ui.summary.update(status="ok", build_hash=code.build_hash, up_to_date=not changed,
                      written=[str(p) for p in changed],
                      functions=[dict(name=f.name, ops_tree=f.ops_tree, ops_graph=f.ops_graph, ops=f.ops,
                                      work_size=f.work_size) for f in code.functions])
    if args.report:
        from fogen.checks.report import build_report, format_report

        with ui.stage("compiling for the size report (host and Cortex-M4F, double and float)"):
            with tempfile.TemporaryDirectory(prefix="fogen-report-") as tmp:
                report = build_report(ctrl, Path(tmp), precisions=(precision, _other(precision)), emitted=code)
        ui.result(format_report(report))
        if dataclasses.is_dataclass(report):
            ui.summary["report"] = dataclasses.asdict(report)
    return EXIT_OK


def _check_build(ui: _Ui, spec, model, out_dir: Path, stamp: str, precision: str, history: str | None) -> int:
    """build --check: exit 0 when out_dir holds exactly what build would write, 1 with the
    files that differ or are missing; writes nothing. An intact folder of this build is
    judged from its manifest's checksums alone; otherwise the code is emitted in memory
    and compared file by file."""
    from fogen.codegen.emit import emit
    from fogen.codegen.output import compare, differences

    found = differences(out_dir, spec.name, stamp)
    if any(d.file == f"{spec.name}.json" and d.reason != "edited" for d in found):
        ctrl = _derive(ui, spec, model)
        with ui.stage(f"emitting C ({precision}) to compare"):
            found = compare(emit(ctrl, precision, history), out_dir)
    for d in found:
        ui.result(f"{d.line()} ({out_dir / d.file})")
    ui.summary.update(status="ok" if not found else "differs", build_hash=stamp, up_to_date=not found,
                      differences=[dict(file=d.file, reason=d.reason) for d in found], written=[])
    if not found:
        ui.result(f"{out_dir}: up to date (build {stamp[:12]})")
        return EXIT_OK
    ui.result(f"{out_dir}: {len(found)} file{'s' * (len(found) != 1)} differ{'s' * (len(found) == 1)} from what "
              f"`fogen build {echo(spec.source, 120)}` writes: regenerate (or restore the edited files)")
    return EXIT_VERIFY_FAILED


class _VerificationFailed(FogenError):
    exit_code = EXIT_VERIFY_FAILED


def _other(precision: str) -> str:
    return "float" if precision == "double" else "double"


def cmd_verify(args, ui: _Ui) -> int:
    from fogen.checks.verify import verify
    from fogen.codegen.emit import emit

    spec, precision = _load(ui, args.spec, args.precision, args.runtime_gains)
    ctrl = _derive(ui, spec)
    with ui.stage(f"emitting C ({precision})"):
        code = emit(ctrl, precision)
    with ui.stage(f"checking at {args.points} random points (seed {args.seed})"):
        report = verify(ctrl, code, points=args.points, seed=args.seed)
    for check in report.checks:
        ui.result(check.line())
    strict_failure = args.strict and report.passed and bool(report.warned)
    passed = report.passed and not strict_failure
    verdict = "all checks passed" if passed else "VERIFICATION FAILED"
    if strict_failure:
        verdict += f" (--strict: {len(report.warned)} WARN)"
    ui.result(f"{spec.name}: {verdict}")
    ui.summary.update(
        command="verify", name=spec.name, status="ok" if passed else "failed", passed=passed, strict=args.strict,
        precision=precision, points=args.points, seed=args.seed, checks=[c.summary() for c in report.checks])
    return EXIT_OK if passed else EXIT_VERIFY_FAILED


def cmd_simulate(args, ui: _Ui) -> int:
    from fogen.codegen.emit import emit
    from fogen.frontend.schema import DEFAULT_SUBSTEPS, simulation_size_problem
    from fogen.frontend.spec import simulation_overrides
    from fogen.simulation.sensor import check_mode as check_noise_mode
    from fogen.simulation.simulate import plot, simulate, write_csv

    if args.dr == "on-target" and args.mode != "sampled":
        raise FogenError("option --dr on-target needs --mode sampled (the joint driver has no samples of r)")
    if args.solver != "pece" and args.mode != "joint":
        raise FogenError(f"option --solver {args.solver} integrates the continuous-time loop: give --mode joint")
    overrides, labels = _precision_override(args)
    labels.update({"simulation.t_end": "option --t-end", "simulation.h": "option --step",
                   "design.robust": "option --robust", "simulation.noise.std": "option --noise",
                   "simulation.noise.seed": "option --noise-seed"})
    # the options go through the spec's own validation (same checks and messages as YAML values)
    spec = simulation_overrides(_load(ui, args.spec)[0], t_end=args.t_end, h=args.step, robust=args.robust,
                                noise=args.noise, noise_seed=args.noise_seed, extra=overrides, labels=labels)
    line = spec.lines.get("simulation.noise")
    check_noise_mode(spec.simulation.noise, args.mode, args.solver, f"{spec.source}:{line}" if line else spec.source)
    out_dir = check_output_dir(args.output if args.output else Path("out") / spec.name)
    if args.mode == "sampled" and spec.simulation is not None:      # before any work: the sampled loop's size
        h = spec.integrator.h if spec.integrator is not None else spec.simulation.h
        problem = simulation_size_problem(spec.simulation.t_end, h, args.substeps or DEFAULT_SUBSTEPS,
                                          args.log == "nodes")
        if problem:
            raise FogenError(f"{echo(args.spec, 120)}: --substeps {args.substeps or DEFAULT_SUBSTEPS}, "
                             f"--log {args.log}: {problem}")
    ctrl = _derive(ui, spec)
    with ui.stage(f"emitting C ({spec.precision})"):
        code = emit(ctrl, spec.precision, substeps=args.substeps)
    result = simulate(ctrl, code, uncontrolled=args.uncontrolled, progress=not ui.quiet, mode=args.mode,
                      dr=args.dr, solver=args.solver, samples_only=args.mode == "sampled" and args.log == "samples")
    tag = "_uncontrolled" if args.uncontrolled else (f"_{args.robust}" if args.robust else "")
    try:
        csv_path = write_csv(result, out_dir / f"{spec.name}{tag}.csv")
        plots = [] if args.no_plots else plot(result, out_dir, suffix=tag)
    except OSError as exc:
        raise FogenError(f"cannot write {echo(out_dir, 120)}: {exc.strerror or exc}") from None
    ui.result(f"wrote {csv_path} ({len(result.data)} rows; {result.dr_method})")
    for note in result.notes:
        ui.note(note)
    for path in plots:
        ui.result(f"wrote {path}")
    for warning in result.warnings:
        ui.warn(warning.message)
    ui.result(result.summary())
    import numpy as np

    ui.summary.update(
        command="simulate", name=spec.name, status=result.outcome, stopped=result.stopped,
        step_errors=result.sidecar()["step_errors"], csv=str(csv_path), plots=[str(p) for p in plots],
        rows=len(result.data),
        t_end=float(result.t[-1]), final_abs_z1=float(abs(result.column("z1")[-1])),
        sup_abs_u=float(np.max(np.abs(result.column("u")))), wall_time=result.wall_time,
        dr_method=result.dr_method, precision=spec.precision, mode=result.mode, substeps=result.substeps,
        solver=result.solver, solver_id=result.solver_id, logged=result.logged, noise=result.sensor,
        run_warnings=[w.record() for w in result.warnings])
    return EXIT_OK if result.outcome == "ok" else EXIT_DIVERGED


def cmd_fmu(args, ui: _Ui) -> int:
    from fogen.codegen.emit import emit
    from fogen.design.model import build_model
    from fogen.fmu.export import check_request, check_targets, export

    spec, precision = _load(ui, args.spec, args.precision, args.runtime_gains)
    out_dir = check_output_dir(args.output)
    model = build_model(spec)
    check_request(model, spec.source, args.fmi, args.dr, args.plant)
    check_targets(out_dir, spec.name, args.plant, args.force)
    ui.summary.update(command="fmu", name=spec.name, output=str(out_dir), fmi=args.fmi, precision=precision,
                      plant=args.plant, dr=args.dr, runtime_gains=spec.design.runtime_gains)
    ctrl = _derive(ui, spec, model)
    with ui.stage(f"emitting C ({precision})"):
        code = emit(ctrl, precision)
    with ui.stage(f"building the FMI {args.fmi}.0 co-simulation FMU{'s' if args.plant else ''}"):
        written = export(ctrl, code, out_dir, fmi=args.fmi, dr=args.dr, plant=args.plant, force=args.force)
    for fmu in written:
        ui.result(f"wrote {fmu.path} ({fmu.interface.kind}, FMI {args.fmi}.0, {fmu.size / 1024:.1f} kB, "
                  f"token {fmu.token})")
    ui.summary.update(status="ok", build_hash=code.build_hash,
                      written=[dict(path=str(f.path), kind=f.interface.kind, identifier=f.interface.identifier,
                                    token=f.token, bytes=f.size) for f in written])
    return EXIT_OK


def cmd_paper(args, ui: _Ui) -> int:
    from fogen.study.paper import run_deployable, run_real_plant, run_study

    if args.deployable and args.real_plant:
        raise FogenError("--deployable and --real-plant are two separate studies: give one of them")
    if args.deployable:
        out_dir = check_output_dir(args.output if args.output else Path("docs/paper/deployable"))
        study = run_deployable(out_dir=out_dir, quick=args.quick, progress=not ui.quiet)
    elif args.real_plant:
        out_dir = check_output_dir(args.output if args.output else Path("docs/paper"))
        study = run_real_plant(out_dir=out_dir, quick=args.quick, progress=not ui.quiet)
    else:
        out_dir = check_output_dir(args.output if args.output else Path("docs/paper"))
        study = run_study(out_dir=out_dir, quick=args.quick, progress=not ui.quiet)
    plant = study if args.real_plant else getattr(study, "real_plant", None)
    if plant is not None:                 # the real-plant goals, met / MISSED (fogen/study/real_plant.py)
        from fogen.study.real_plant import goal_line

        for g in plant.goals:
            ui.result(f"real plant goal: {goal_line(g)}")
        ui.result(f"wrote {plant.page}")
    if not args.real_plant:
        ui.result(f"wrote {out_dir / 'README.md'}")
    return EXIT_OK if study.ok else EXIT_VERIFY_FAILED


def cmd_show(args, ui: _Ui) -> int:
    from fogen.design.show import render_latex, render_text

    spec, _precision = _load(ui, args.spec)
    ctrl = _derive(_Ui(quiet=True), spec)
    sys.stdout.write(render_latex(ctrl) if args.latex else render_text(ctrl))
    return EXIT_OK


# --- parser -------------------------------------------------------------------------------

def cmd_sweep(args, ui: _Ui) -> int:
    from fogen.sweep.command import cmd_sweep as run

    return run(args)


def cmd_tune(args, ui: _Ui) -> int:
    from fogen.sweep.command import cmd_tune as run

    return run(args)


def cmd_examples(args, ui: _Ui) -> int:
    from fogen.core.examples import FILE_KINDS, copy_example, examples, find_example

    if args.name is None:
        listed = examples()
        width = max(len(e.name) for e in listed)
        kinds = max(len(k.name) for k in FILE_KINDS)
        for e in listed:
            print(f"{e.name:<{width}}  {e.kind.name:<{kinds}}  {e.description}")
        return 0
    kind = find_example(args.name).kind
    path = copy_example(args.name, Path.cwd())
    print(f"wrote {path} (a {kind.name}: {kind.use.replace('FILE', path.name)})")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) and the exit codes in every help."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def _count(minimum: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer ({what}), got '{echo(text)}'") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{what} must be >= {minimum}, got {value}")
        return value
    return parse


def make_parser() -> argparse.ArgumentParser:
    from fogen import __version__

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="no progress on stderr (warnings and errors still)")
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the traceback of an error")
    machine = argparse.ArgumentParser(add_help=False)
    machine.add_argument("--json", action="store_true",
                         help="print one JSON summary object on stdout (and nothing else there)")

    kw = dict(formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXIT_CODES)
    p = _Parser(prog="fogen", description=(
        "Adaptive backstepping controllers for fractional-order strict-feedback "
        "systems (Li, Wen, Zou), generated as C from a YAML plant spec."), **kw)
    p.add_argument("--version", action="version", version=f"fogen {__version__}")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr (warnings and errors still)")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    b = sub.add_parser("build", parents=[common, machine], help="derive the controller and write C to generated/<name>/",
                       **kw)
    b.add_argument("spec", help="plant spec (YAML)")
    b.add_argument("-o", "--output", help="output folder (default generated/<name>)")
    b.add_argument("--precision", choices=("double", "float"), help="scalar type (default: the spec's, else double)")
    b.add_argument("--history", choices=("double", "float"),
                   help="type of the integrator history (default: the scalar type; see docs/integrator.md)")
    b.add_argument("--runtime-gains", action="store_true",
                   help="the gains as a <name>_gains struct set at run time (<name>_set_gains), not constants "
                        "(= design.runtime_gains: true; docs/method.md#runtime-gains)")
    b.add_argument("--force", action="store_true",
                   help="derive and write even when the output's build stamp matches, and replace "
                        "files in the way that fogen did not write")
    b.add_argument("--check", action="store_true",
                   help="write nothing; exit 0 when the output folder holds exactly what build would "
                        "write, 1 with the files that differ or are missing (for CI and pre-commit)")
    b.add_argument("--report", action="store_true",
                   help="also print .text/.data/.bss, stack and memory for host and Cortex-M4F, double and float")
    b.set_defaults(func=cmd_build)

    v = sub.add_parser("verify", parents=[common, machine], help="check partials, emitted C and the design identity",
                       **kw)
    v.add_argument("spec", help="plant spec (YAML)")
    v.add_argument("--points", type=_count(1, "the number of points"), default=100,
                   help="random points per check, N >= 1 (default 100)")
    v.add_argument("--seed", type=_count(0, "the seed"), default=1, help="seed of the random points, >= 0 (default 1)")
    v.add_argument("--precision", choices=("double", "float"), help="scalar type (default: the spec's)")
    v.add_argument("--runtime-gains", action="store_true",
                   help="verify the runtime-gain build (random gains; and against the constant build)")
    v.add_argument("--strict", action="store_true", help="a WARN fails too (exit 1), not only a FAIL")
    v.set_defaults(func=cmd_verify)

    m = sub.add_parser("simulate", parents=[common, machine],
                       help="run the closed loop through the emitted C; CSV and plots", **kw)
    m.add_argument("spec", help="plant spec (YAML)")
    m.add_argument("-o", "--output", help="output folder (default out/<name>)")
    m.add_argument("--uncontrolled", action="store_true", help="u = 0 (the plant alone)")
    m.add_argument("--t-end", metavar="T", help="horizon [s] (default: the spec's simulation.t_end)")
    m.add_argument("--step", metavar="H", help="integration step [s] (default: the spec's simulation.h)")
    m.add_argument("--robust", choices=("sg", "sign", "atan10"),
                   help="robust-term variant replacing sg(z_n, eps) in u and the D_hat law")
    m.add_argument("--precision", choices=("double", "float"), help="scalar type (default: the spec's)")
    m.add_argument("--no-plots", action="store_true", help="write the CSV only")
    m.add_argument("--mode", choices=("sampled", "joint"), default="sampled",
                   help="sampled: the shipped step with u held, plant on h/substeps (default); "
                        "joint: plant and controller integrated together")
    m.add_argument("--solver", choices=("pece", "implicit", "implicit-trapezoid"), default="pece",
                   help="joint mode: pece = the emitted C (default); implicit = the continuous-time reference "
                        "(fractional backward Euler solved by Newton); implicit-trapezoid = the product "
                        "trapezoid solved by Newton")
    m.add_argument("--substeps", type=_count(1, "the number of substeps"), help="plant nodes per sample in sampled mode (default 10)")
    m.add_argument("--log", choices=("samples", "nodes"), default="samples",
                   help="sampled mode: the CSV rows at the samples t = k h (default; u is held between them) "
                        "or at every plant node (h / substeps; ten times the rows)")
    m.add_argument("--noise", metavar="STD", help="white measurement noise of this std on every x_i, as the "
                   "step sees it (sets simulation.noise.std; 0: none; sampled mode; docs/method.md#measurement-noise)")
    m.add_argument("--noise-seed", metavar="S", help="the noise's seed (sets simulation.noise.seed, default 0)")
    m.add_argument("--dr", choices=("exact", "on-target"), default="exact",
                   help="D^alpha r: exact (closed form or quadrature, default) or on-target (sampled mode: "
                        "<name>_ref_step from the samples of r, as firmware computes it)")
    m.set_defaults(func=cmd_simulate)

    f = sub.add_parser("fmu", parents=[common, machine], help="export the controller (and with --plant the plant) "
                       "as FMI co-simulation FMUs (docs/fmu.md)", **kw)
    f.add_argument("spec", help="plant spec (YAML)")
    f.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder: DIR/<name>.fmu")
    f.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    f.add_argument("--precision", choices=("double", "float"), help="scalar type (default: the spec's)")
    f.add_argument("--plant", action="store_true",
                   help="also DIR/<name>_plant.fmu: the spec's plant (its simulation section) on h/substeps")
    f.add_argument("--dr", choices=("exact", "on-target"), default="exact",
                   help="exact: D^alpha r is an input dr (default); on-target: the FMU computes it from the "
                        "samples of r (<name>_ref_step), no dr input")
    f.add_argument("--runtime-gains", action="store_true",
                   help="the gains as tunable parameters (= design.runtime_gains: true)")
    f.add_argument("--force", action="store_true", help="replace a file in the way that fogen did not write")
    f.set_defaults(func=cmd_fmu)

    pp = sub.add_parser("paper", parents=[common], help="reproduce the paper's simulation study into docs/paper/", **kw)
    pp.add_argument("-o", "--output", help="output folder (default docs/paper, with --deployable docs/paper/deployable)")
    pp.add_argument("--quick", action="store_true", help="short horizons (a smoke test, not the study)")
    pp.add_argument("--deployable", action="store_true",
                    help="the long runs of the deployable-variant table (600 s) and the 1e4 s goal runs (minutes)")
    pp.add_argument("--real-plant", action="store_true",
                    help="only the real-plant runs (noise x actuator limit) into OUTPUT/real_plant.md (part of the "
                         "full study; minutes, the 1e4 s runs most of it)")
    pp.set_defaults(func=cmd_paper)

    s = sub.add_parser("show", parents=[common], help="print the derived design", **kw)
    s.add_argument("spec", help="plant spec (YAML)")
    s.add_argument("--latex", action="store_true", help="print as a LaTeX align* block")
    s.set_defaults(func=cmd_show)

    e = sub.add_parser("examples", parents=[common], help="list the bundled examples (specs, sweep configs, "
                       "tuning spaces), or copy one to the current folder", **kw)
    e.add_argument("name", nargs="?", help="example to copy as NAME.yaml (never overwrites)")
    e.set_defaults(func=cmd_examples)

    from fogen.sweep.command import add_executor_options   # argparse only; dask/optuna load on use

    w = sub.add_parser("sweep", parents=[common], help="run the closed loop over a sweep of parameters "
                       "(SWEEP.yaml); Parquet, plots", **kw)
    w.add_argument("spec", help="plant spec (YAML)")
    w.add_argument("--over", required=True, metavar="SWEEP.yaml", help="the quantities and how to sample them")
    w.add_argument("-o", "--output", required=True, metavar="DIR", help="results folder")
    add_executor_options(w)
    w.add_argument("--resume", action="store_true", help="continue DIR: skip the cases that have a row")
    w.add_argument("--csv", action="store_true", help="also write results.csv")
    w.add_argument("--chunk", type=int, default=1, help="cases per task (default 1)")
    w.add_argument("--no-plots", action="store_true", help="results only")
    w.set_defaults(func=cmd_sweep)

    t = sub.add_parser("tune", parents=[common], help="tune design gains with optuna TPE on a robustness "
                       "sweep (SPACE.yaml)", **kw)
    t.add_argument("spec", help="plant spec (YAML)")
    t.add_argument("--space", required=True, metavar="SPACE.yaml", help="search space, robustness sweep, objective")
    t.add_argument("--trials", required=True, type=int, metavar="N", help="complete trials the study should have")
    t.add_argument("-o", "--output", required=True, metavar="DIR", help="study folder (study.db, best.yaml)")
    add_executor_options(t)
    t.add_argument("--no-plots", action="store_true", help="no optuna plots")
    t.set_defaults(func=cmd_tune)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    ui = _Ui(quiet=args.quiet, as_json=getattr(args, "json", False))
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


if __name__ == "__main__":
    sys.exit(main())

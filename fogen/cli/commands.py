"""The `fogen` commands: each takes the parsed arguments and the Ui, returns the exit code;
the spec enters the pipeline (fogen.codegen.pipeline.Build) once per command."""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
from pathlib import Path

from fogen.core.errors import EXIT_DIVERGED, EXIT_OK, EXIT_VERIFY_FAILED, FogenError, echo, one_line
from fogen.core.files import check_output_dir


class Ui:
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

def _load(ui: Ui, spec_path: str, precision: str | None = None, runtime_gains: bool = False):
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


def _build(ui: Ui, spec, precision: str | None = None, history: str | None = None, substeps: int | None = None):
    """The spec through the pipeline (fogen.codegen.pipeline.Build), its stages shown as progress."""
    from fogen.codegen.pipeline import Build, BuildOptions

    return Build(spec, BuildOptions(precision=precision, history=history, substeps=substeps), stage=ui.stage)


# --- commands -----------------------------------------------------------------------------

def cmd_build(args, ui: Ui) -> int:
    spec, precision = _load(ui, args.spec, args.precision, args.runtime_gains)
    history = args.history or precision
    default_dir = Path("generated") / spec.name
    if args.check:
        out_dir = Path(args.output) if args.output else default_dir
    else:
        out_dir = check_output_dir(args.output if args.output else default_dir)
    b = _build(ui, spec, precision, args.history)
    stamp = b.build_hash
    ui.summary.update(command="build", name=spec.name, output=str(out_dir), precision=precision, history=history,
                      runtime_gains=spec.design.runtime_gains)
    if args.check:
        return _check_build(ui, b, out_dir)
    if b.up_to_date(out_dir) and not args.report and not args.force:
        ui.result(f"{out_dir}: up to date (build {stamp[:12]}; nothing derived or written)")
        ui.summary.update(status="ok", build_hash=stamp, up_to_date=True, written=[])
        return EXIT_OK
    check = b.self_check()
    ui.summary["self_check"] = dict(passed=check.passed, comparisons=check.comparisons, points=check.points,
                                    worst=check.worst)
    if not check.passed:
        raise _VerificationFailed(check.line())
    ui.progress(f"fogen: {check.line()}")
    code = b.code
    if b.model.h is None:
        ui.warn(f"{args.spec}: no sampling period (integrator.h or simulation.h): "
                "the controller step and the simulation driver are not emitted")
    changed = b.write(out_dir, force=args.force)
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
                report = build_report(b.derivation, Path(tmp), precisions=(precision, _other(precision)),
                                      emitted=code)
        ui.result(format_report(report))
        if dataclasses.is_dataclass(report):
            ui.summary["report"] = dataclasses.asdict(report)
    return EXIT_OK


def _check_build(ui: Ui, b, out_dir: Path) -> int:
    """build --check: exit 0 when out_dir holds exactly what build would write, 1 with the
    files that differ or are missing; writes nothing (Build.differences)."""
    found = b.differences(out_dir)
    for d in found:
        ui.result(f"{d.line()} ({out_dir / d.file})")
    ui.summary.update(status="ok" if not found else "differs", build_hash=b.build_hash, up_to_date=not found,
                      differences=[dict(file=d.file, reason=d.reason) for d in found], written=[])
    if not found:
        ui.result(f"{out_dir}: up to date (build {b.build_hash[:12]})")
        return EXIT_OK
    ui.result(f"{out_dir}: {len(found)} file{'s' * (len(found) != 1)} differ{'s' * (len(found) == 1)} from what "
              f"`fogen build {echo(b.spec.source, 120)}` writes: regenerate (or restore the edited files)")
    return EXIT_VERIFY_FAILED


class _VerificationFailed(FogenError):
    exit_code = EXIT_VERIFY_FAILED


def _other(precision: str) -> str:
    return "float" if precision == "double" else "double"


def cmd_verify(args, ui: Ui) -> int:
    from fogen.checks.verify import verify

    spec, precision = _load(ui, args.spec, args.precision, args.runtime_gains)
    b = _build(ui, spec, precision)
    code = b.code
    with ui.stage(f"checking at {args.points} random points (seed {args.seed})"):
        report = verify(b.derivation, code, points=args.points, seed=args.seed, build=b)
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


def cmd_simulate(args, ui: Ui) -> int:
    from fogen.frontend.schema import DEFAULT_SUBSTEPS, simulation_size_problem
    from fogen.frontend.spec import simulation_overrides
    from fogen.simulation.sensor import check_mode as check_noise_mode
    from fogen.simulation.outputs import check_format, write_log
    from fogen.simulation.simulate import plot, simulate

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
    check_format(args.log_format)
    if args.mode == "sampled" and spec.simulation is not None:      # before any work: the sampled loop's size
        h = spec.integrator.h if spec.integrator is not None else spec.simulation.h
        problem = simulation_size_problem(spec.simulation.t_end, h, args.substeps or DEFAULT_SUBSTEPS,
                                          args.log == "nodes")
        if problem:
            raise FogenError(f"{echo(args.spec, 120)}: --substeps {args.substeps or DEFAULT_SUBSTEPS}, "
                             f"--log {args.log}: {problem}")
    b = _build(ui, spec, substeps=args.substeps)
    result = simulate(b, uncontrolled=args.uncontrolled, progress=not ui.quiet, mode=args.mode,
                      dr=args.dr, solver=args.solver, samples_only=args.mode == "sampled" and args.log == "samples")
    tag = "_uncontrolled" if args.uncontrolled else (f"_{args.robust}" if args.robust else "")
    try:
        csv_path = write_log(result, out_dir / f"{spec.name}{tag}.{args.log_format}", args.log_format)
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
        step_errors=result.sidecar()["step_errors"], table=str(csv_path), format=args.log_format,
        csv=str(csv_path) if args.log_format == "csv" else None, plots=[str(p) for p in plots],
        rows=len(result.data),
        t_end=float(result.t[-1]), final_abs_z1=float(abs(result.column("z1")[-1])),
        sup_abs_u=float(np.max(np.abs(result.column("u")))), wall_time=result.wall_time,
        dr_method=result.dr_method, precision=spec.precision, mode=result.mode, substeps=result.substeps,
        solver=result.solver, solver_id=result.solver_id, logged=result.logged, noise=result.sensor,
        run_warnings=[w.record() for w in result.warnings])
    return EXIT_OK if result.outcome == "ok" else EXIT_DIVERGED


def cmd_fmu(args, ui: Ui) -> int:
    from fogen.fmu.export import check_request, check_targets, export

    spec, precision = _load(ui, args.spec, args.precision, args.runtime_gains)
    out_dir = check_output_dir(args.output)
    b = _build(ui, spec, precision)
    check_request(b.model, spec.source, args.fmi, args.dr, args.plant)
    check_targets(out_dir, spec.name, args.plant, args.force)
    ui.summary.update(command="fmu", name=spec.name, output=str(out_dir), fmi=args.fmi, precision=precision,
                      plant=args.plant, dr=args.dr, runtime_gains=spec.design.runtime_gains)
    code = b.code
    with ui.stage(f"building the FMI {args.fmi}.0 co-simulation FMU{'s' if args.plant else ''}"):
        written = export(b.derivation, code, out_dir, fmi=args.fmi, dr=args.dr, plant=args.plant, force=args.force)
    for fmu in written:
        ui.result(f"wrote {fmu.path} ({fmu.interface.kind}, FMI {args.fmi}.0, {fmu.size / 1024:.1f} kB, "
                  f"token {fmu.token})")
    ui.summary.update(status="ok", build_hash=code.build_hash,
                      written=[dict(path=str(f.path), kind=f.interface.kind, identifier=f.interface.identifier,
                                    token=f.token, bytes=f.size) for f in written])
    return EXIT_OK


def cmd_paper(args, ui: Ui) -> int:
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


def cmd_show(args, ui: Ui) -> int:
    from fogen.design.show import render_latex, render_text

    spec, _precision = _load(ui, args.spec)
    derivation = _build(Ui(quiet=True), spec).derivation
    sys.stdout.write(render_latex(derivation) if args.latex else render_text(derivation))
    return EXIT_OK


# --- parser -------------------------------------------------------------------------------

def cmd_sweep(args, ui: Ui) -> int:
    from fogen.sweep.command import cmd_sweep as run

    return run(args)


def cmd_tune(args, ui: Ui) -> int:
    from fogen.sweep.command import cmd_tune as run

    return run(args)


def cmd_examples(args, ui: Ui) -> int:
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

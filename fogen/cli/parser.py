"""The `fogen` argument parser (the usage is in fogen.cli's docstring)."""

from __future__ import annotations

import argparse

from fogen.core.errors import EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERNAL, EXIT_OK, EXIT_VERIFY_FAILED, echo, one_line

from fogen.cli.commands import cmd_build, cmd_examples, cmd_fmu, cmd_paper, cmd_show, cmd_simulate, cmd_sweep, cmd_tune, cmd_verify


EXIT_CODES = f"""exit status:
  {EXIT_OK}  ok
  {EXIT_VERIFY_FAILED}  verification failed (verify; build's self-check)
  {EXIT_BAD_INPUT}  bad input: spec, option or output path (one line on stderr, nothing written)
  {EXIT_DIVERGED}  simulation diverged, or its controller step refused samples (simulate)
  {EXIT_INTERNAL}  internal error (one line; run with --debug for the traceback)"""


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
    m.add_argument("--no-plots", action="store_true", help="write the table only")
    m.add_argument("--format", choices=("csv", "npz", "parquet"), default="csv", dest="log_format",
                   help="the run's table: csv (default; exact text, slow for long runs), npz (numpy, the exact "
                        "doubles, fast) or parquet (pyarrow: the `sweep` extra)")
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

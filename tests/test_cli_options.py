"""CLI conventions (issue 10.7) and the options of issue 8, in process (fogen.cli.main).

Exit codes 0/1/2/3/4, -h/--help everywhere with the exit codes, --json (one
object on stdout, nothing else there), -q (no progress), --debug (tracebacks),
`simulate --step`, `verify --points N >= 1`, output paths checked before any
work, overrides through the spec reader, the build self-check; and a fuzz run
of the overrides and -o paths: one line on stderr, exit 2, nothing written,
never a traceback.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.helpers import EXAMPLES

import fogen.codegen.pipeline as pipeline_module
import fogen.design.derive as derive_module
from fogen.cli import main
from fogen.core.errors import FogenError

GOOD = EXAMPLES / "paper_second_order.yaml"


def run(capsys, *argv) -> tuple[int, str, str]:
    """main(argv) -> (exit status, stdout, stderr); argparse's exits included."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


class _Reached(FogenError):
    exit_code = 99


@pytest.fixture
def no_derivation(monkeypatch):
    """Make reaching the derivation visible (exit 99) instead of doing it."""
    def reached(*_a, **_k):
        raise _Reached("the derivation was reached")
    monkeypatch.setattr(derive_module, "derive", reached)
    monkeypatch.setattr(pipeline_module, "_load", lambda *_a: None)    # no emitted-code cache hit


# --- help and exit codes ------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [["--help"], ["-h"], ["build", "-h"], ["verify", "--help"], ["simulate", "-h"],
                                  ["show", "-h"], ["paper", "-h"]])
def test_help_everywhere_lists_the_exit_codes(capsys, argv):
    code, out, _ = run(capsys, *argv)
    assert code == 0 and "usage: fogen" in out
    for status in ("0  ok", "1  verification failed", "2  bad input", "3  simulation diverged",
                   "4  internal error"):
        assert status in out


def test_simulate_takes_step_not_h(capsys, tmp_path):
    code, out, err = run(capsys, "simulate", GOOD, "--t-end", "0.5", "--step", "1/50", "--no-plots", "-q",
                         "--json", "-o", tmp_path)
    assert code == 0, err
    summary = json.loads(out)
    assert summary["rows"] > 1 and summary["t_end"] == 0.5
    code, out, _ = run(capsys, "simulate", GOOD, "-h")
    assert code == 0 and "--step H" in out


def test_usage_errors_are_one_line_exit_2(capsys):
    for argv in (["build"], ["simulate", GOOD, "--t-end"], ["verify", GOOD, "--bogus"], ["nope"]):
        code, out, err = run(capsys, *argv)
        assert code == 2 and out == ""
        assert "error:" in one_error_line(err)


# --- --json, -q, --debug --------------------------------------------------------------------------

def test_build_json_is_the_only_stdout(capsys, tmp_path):
    code, out, err = run(capsys, "build", GOOD, "-o", tmp_path / "gen", "--json")
    assert code == 0, err
    summary = json.loads(out)                       # exactly one JSON document
    assert summary["command"] == "build" and summary["status"] == "ok" and summary["exit_code"] == 0
    assert sorted(Path(p).name for p in summary["written"]) == sorted(p.name for p in (tmp_path / "gen").iterdir())
    assert summary["self_check"]["passed"] and summary["self_check"]["comparisons"] > 0
    assert "deriving" in err                        # progress stays on stderr
    code, out, err = run(capsys, "build", GOOD, "-o", tmp_path / "gen", "--json", "-q")
    assert code == 0 and json.loads(out)["up_to_date"] is True and err == ""


def _strings_that_are_numbers(value) -> list[str]:
    if isinstance(value, dict):
        return [s for v in value.values() for s in _strings_that_are_numbers(v)]
    if isinstance(value, list):
        return [s for v in value for s in _strings_that_are_numbers(v)]
    return [value] if isinstance(value, str) and value.strip().lower() in ("nan", "inf", "-inf", "infinity") else []


def test_verify_json_and_quiet(capsys):
    """Every check has a status ok | warn | fail | skip; its figures are numbers or null (the
    sampled-data WARN used to read "comparisons": 0, "worst": "nan"); a WARN passes."""
    code, out, err = run(capsys, "verify", GOOD, "--points", "3", "--json", "-q")
    assert code == 0 and err == ""
    summary = json.loads(out)
    checks = summary["checks"]
    assert summary["passed"] and summary["status"] == "ok" and summary["strict"] is False
    # the paper's eps(t) -> 0, and its own run chatters (the closed-loop run)
    assert [c["status"] for c in checks] == ["ok", "ok", "ok", "warn", "warn"]
    assert [c["comparisons"] > 0 for c in checks[:3]] == [True] * 3
    warn = checks[3]
    assert warn["passed"] is True and warn["comparisons"] is None and "lambda*" in warn["message"]
    assert checks[4]["name"].startswith("closed-loop run") and "u chatters" in checks[4]["message"]
    for c in checks:
        assert all(c[key] is None or isinstance(c[key], (int, float)) for key in ("worst", "tolerance"))
    assert _strings_that_are_numbers(summary) == []


def test_verify_strict_fails_on_a_warn(capsys, tmp_path):
    code, out, err = run(capsys, "verify", GOOD, "--points", "2", "--strict", "-q")
    assert code == 1 and out.splitlines()[3].startswith("WARN ")
    assert out.splitlines()[-1].endswith("VERIFICATION FAILED (--strict: 2 WARN)")
    code, out, _ = run(capsys, "verify", GOOD, "--points", "2", "--strict", "--json", "-q")
    summary = json.loads(out)
    assert code == 1 and summary["exit_code"] == 1 and summary["status"] == "failed" and not summary["passed"]
    assert summary["strict"] is True and [c["status"] for c in summary["checks"]][3] == "warn"
    # the sampled preset WARNs: from 2 corners of its region the guard strands the loop outside it
    code, out, err = run(capsys, "verify", EXAMPLES / "paper_second_order_sampled.yaml", "--points", "2",
                         "--strict", "-q")
    assert code == 1 and "does not return to the region" in out.splitlines()[-2], out + err
    # without the guard it has no WARN: --strict passes it
    spec = tmp_path / "sampled.yaml"
    spec.write_text((EXAMPLES / "paper_second_order_sampled.yaml").read_text() + "region:\n  guard: false\n")
    code, out, err = run(capsys, "verify", spec, "--points", "2", "--strict", "-q")
    assert code == 0 and out.splitlines()[-1].endswith("all checks passed"), out + err


def test_check_statuses_and_json_numbers():
    from fogen.checks.results import VERDICTS, CheckResult, SampledCheck

    assert CheckResult("c", 3, 1e-13, 1e-9, "").verdict == "ok"
    assert CheckResult("c", 3, math.nan, 1e-9, "").summary()["worst"] is None
    assert CheckResult("c", 3, math.inf, 1e-9, "x").summary()["status"] == "fail"
    assert CheckResult("p", 0, 0.0, 1e-9, "", applicable=False).verdict == "skip"
    for status, verdict in (("ok", "ok"), ("WARN", "warn"), ("FAIL", "fail"), ("skip", "skip")):
        check = SampledCheck("s", 0, math.nan, 0.9, "", status=status, message="m")
        assert check.verdict == verdict in VERDICTS and check.summary()["comparisons"] is None
        assert check.summary()["worst"] is None


def test_errors_under_json_are_still_one_json_object(capsys, tmp_path):
    spec = tmp_path / "bad.yaml"
    spec.write_text(GOOD.read_text().replace("alpha: 0.95", "alpha: 2"))
    code, out, err = run(capsys, "build", spec, "--json", "-o", tmp_path / "out")
    assert code == 2 and "alpha" in one_error_line(err)
    summary = json.loads(out)
    assert summary["status"] == "error" and summary["exit_code"] == 2 and "alpha" in summary["error"]
    assert not (tmp_path / "out").exists()


def test_internal_errors_exit_4_with_one_line_and_debug_shows_the_traceback(capsys, monkeypatch, tmp_path):
    def broken(*_a, **_k):
        raise RuntimeError("boom\nsecond line")
    monkeypatch.setattr(derive_module, "derive", broken)
    code, out, err = run(capsys, "build", GOOD, "-o", tmp_path / "out", "-q")
    line = one_error_line(err)
    assert code == 4 and "internal error: RuntimeError: boom second line" in line and "--debug" in line
    code, _, err = run(capsys, "build", GOOD, "-o", tmp_path / "out", "--debug", "-q")
    assert code == 4 and "Traceback" in err and "RuntimeError" in err


# --- verify --points / --seed -----------------------------------------------------------------

@pytest.mark.parametrize("argv, fragment", [(["--points", "0"], ">= 1"), (["--points", "-5"], ">= 1"),
                                           (["--points", "x"], "expected an integer"), (["--seed", "-1"], ">= 0")])
def test_verify_rejects_empty_or_negative_counts(capsys, no_derivation, argv, fragment):
    code, out, err = run(capsys, "verify", GOOD, *argv)
    assert code == 2 and out == "" and fragment in one_error_line(err)


def test_a_check_without_comparisons_does_not_pass():
    from fogen.checks.results import CheckResult, VerifyReport

    empty = CheckResult("c", 0, 0.0, 1e-9, "")
    assert not empty.passed and "FAIL" in empty.line()
    skipped = CheckResult("partials", 0, 0.0, 1e-9, "", applicable=False)
    assert not skipped.passed and skipped.line().startswith("n/a")
    assert not VerifyReport("x", 0, (skipped,)).passed
    assert VerifyReport("x", 1, (skipped, CheckResult("c", 3, 0.0, 1e-9, ""))).passed


def test_verify_of_a_first_order_plant_reports_partials_as_not_applicable(capsys):
    code, out, err = run(capsys, "verify", EXAMPLES / "first_order.yaml", "--points", "2", "-q")
    assert code == 0, err
    assert out.splitlines()[0].startswith("n/a ") and "all checks passed" in out


# --- output paths, checked first ----------------------------------------------------------------

@pytest.mark.parametrize("command", ["build", "simulate"])
def test_bad_output_paths_fail_before_the_derivation(capsys, no_derivation, tmp_path, command):
    (tmp_path / "file").write_text("x")
    for out_path, fragment in ((tmp_path / "file" / "x", "not a directory"), ("/dev/null/x", "not a directory"),
                               (tmp_path / "file", "not a directory"), ("/proc/x", "cannot create folders"),
                               ("a\0b", "NUL")):
        code, out, err = run(capsys, command, GOOD, "-o", out_path)
        assert code == 2 and fragment in one_error_line(err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_good_output_path_reaches_the_derivation(capsys, no_derivation, tmp_path):
    code, _, err = run(capsys, "build", GOOD, "-o", tmp_path / "new" / "deep")
    assert code == 99, err
    assert not (tmp_path / "new").exists()          # the check leaves nothing behind


# --- overrides through the reader ----------------------------------------------------------------

@pytest.mark.parametrize("argv, fragment", [
    (["--t-end", "inf"], "finite"), (["--step", "inf"], "finite"), (["--step", "5", "--t-end", "2"], "larger than"),
    (["--t-end", "1e-9"], "larger than"), (["--step", "1e-12"], "at most 1e+06 steps"), (["--t-end=-1"], "> 0"),
])
def test_simulate_overrides_are_validated_like_the_yaml(capsys, no_derivation, tmp_path, argv, fragment):
    code, _, err = run(capsys, "simulate", GOOD, *argv, "-o", tmp_path / "run")
    line = one_error_line(err)
    assert code == 2 and fragment in line and "option --" in line
    assert not (tmp_path / "run").exists()


def test_precision_override_is_checked_by_the_reader(capsys, tmp_path):
    spec = tmp_path / "big.yaml"
    spec.write_text(GOOD.read_text().replace('"-0.4*x1**2"', '"1e39*x1"'))
    code, _, err = run(capsys, "build", spec, "--precision", "float", "-o", tmp_path / "out")
    assert code == 2 and "float precision" in one_error_line(err) and "--precision" in err
    assert not (tmp_path / "out").exists()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(t_end=st.one_of(st.none(), st.text(max_size=12), st.sampled_from(["0", "-0", "1e400", "1/0", "nan", "2"])),
       step=st.one_of(st.none(), st.text(max_size=12), st.sampled_from(["1e-300", "0.5", "+inf", "3"])),
       out=st.one_of(st.none(), st.text(min_size=1, max_size=20)))
def test_fuzz_overrides_and_output_paths(capsys, tmp_path, monkeypatch, t_end, step, out):
    """Whatever the options, either the input is valid (the derivation is reached:
    exit 99 here) or it is one line on stderr with exit 2 and nothing is written."""
    def reached(*_a, **_k):
        raise _Reached("the derivation was reached")

    work = tmp_path / "fuzz"
    work.mkdir(exist_ok=True)
    before = sorted(os.listdir(work))
    argv = ["simulate", str(GOOD), "--no-plots"]
    argv += [] if t_end is None else [f"--t-end={t_end}"]
    argv += [] if step is None else [f"--step={step}"]
    argv += [] if out is None else [f"--output={out}"]
    with monkeypatch.context() as m:
        m.setattr(derive_module, "derive", reached)
        m.setattr(pipeline_module, "_load", lambda *_a: None)    # no emitted-code cache hit
        m.chdir(work)
        code, stdout, err = run(capsys, *argv)
    assert code in (2, 99), (argv, code, err)
    if code == 2:
        assert one_error_line(err).startswith("fogen"), err
        assert stdout == ""
    assert sorted(os.listdir(work)) == before


# --- item 1: the build self-check --------------------------------------------------------------

def test_build_refuses_to_write_when_the_self_check_fails(capsys, monkeypatch, tmp_path):
    """A derivation bug (here: d(b**p) with a variable exponent taken as p b**(p-1) b',
    the bug the lead fixed) makes build exit 1 with one line and write nothing."""
    from fogen.design.dag import ExprDAG

    original = ExprDAG._diff

    def old_power_rule(self, e, var):
        if e.is_Pow and var in self._sub_deps(e.exp):
            b, p = e.args
            return p * b ** (p - 1) * self._diff(b, var)
        return original(self, e, var)

    monkeypatch.setattr(ExprDAG, "_diff", old_power_rule)
    spec = tmp_path / "power.yaml"
    spec.write_text(GOOD.read_text().replace('"-0.4*x1**2"', '"(2 + x1**2)**x1"'))
    code, out, err = run(capsys, "build", spec, "-o", tmp_path / "out", "-q")
    assert code == 1 and "self-check failed: d alpha1/d x1" in one_error_line(err) and out == ""
    assert not (tmp_path / "out").exists()
    monkeypatch.setattr(ExprDAG, "_diff", original)
    code, _, err = run(capsys, "build", spec, "-o", tmp_path / "out", "-q")
    assert code == 0, err


# --- item 4: the simulator says where the firmware would refuse g ------------------------------

def test_simulate_notes_where_g_is_below_g_min(capsys, tmp_path):
    spec = tmp_path / "small_gain.yaml"
    spec.write_text(GOOD.read_text().replace('g: "1"', 'g: "1e-10*(2 + sin(x1))"'))
    code, out, err = run(capsys, "simulate", spec, "--t-end", "0.05", "--no-plots", "--json", "-o",
                         tmp_path / "run")
    summary = json.loads(out)
    assert code in (0, 3) and any("G_MIN" in w for w in summary["warnings"])
    assert any("ERR_GAIN" in n for n in summary["notes"]), summary


def test_the_spec_g_min_error_reaches_the_cli(capsys, no_derivation, tmp_path):
    spec = tmp_path / "tiny_gain.yaml"
    spec.write_text(GOOD.read_text().replace('g: "1"', 'g: "0*x1+1e-300"'))
    for argv in (["build", spec, "-o", tmp_path / "o"], ["verify", spec], ["simulate", spec, "-o", tmp_path / "o"]):
        code, _, err = run(capsys, *argv)
        assert code == 2 and "G_MIN" in one_error_line(err)

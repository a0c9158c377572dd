"""Issue 17, section 4: no data loss and no unsafe writes.

    9   every file fogen writes outside a build goes through fogen.core.files: a temporary
        file beside the target, then os.replace; a planted symlink is replaced, never followed
    10  simulate onto a full disk leaves the previous CSV and its sidecar as they were
    12  sweep and tune refuse folders (and study databases) that are not theirs
    13  --resume runs again the cases whose row is an error
(11, build over a project's own Makefile, is tests/test_build_check.py.)
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import subprocess
import sys

import pytest

import fogen
from fogen.core import files
from fogen.core.errors import FogenError
from fogen.simulation.simulate import plot, sidecar_path, write_csv
from support.full_disk import fill_disk
from support.helpers import EXAMPLES, ROOT

SPEC_PATH = EXAMPLES / "paper_second_order_tracking.yaml"


def fogen_cli(*args, cwd, env=None):
    env = dict(os.environ if env is None else env, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "fogen", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, env=env, timeout=900)


def plant(tmp_path, name: str, text: str = "precious\n"):
    """A file outside the output folder that a symlink in it points to."""
    victim = tmp_path / f"victim-{name}"
    victim.write_text(text)
    return victim


def one_error_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fogen: error: ") and "Traceback" not in stderr, stderr
    return lines[0]


# --- the helper -------------------------------------------------------------------------

def test_replace_atomically_replaces_a_symlink_and_leaves_its_target(tmp_path):
    victim = plant(tmp_path, "a")
    link = tmp_path / "out" / "summary.md"
    link.parent.mkdir()
    os.symlink(victim, link)
    files.write_atomic(link, "new\n")
    assert victim.read_text() == "precious\n"
    assert not link.is_symlink() and link.read_text() == "new\n"
    assert [p.name for p in link.parent.iterdir()] == ["summary.md"]          # no temporary left


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "a.txt"
    target.write_text("old\n")
    fill_disk(monkeypatch)
    with pytest.raises(OSError, match="No space left"):
        files.write_atomic(target, "new " * 1000)
    assert target.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


@pytest.mark.parametrize("mask", [0o022, 0o077])
def test_written_files_follow_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        files.write_atomic(tmp_path / "a.txt", "x")
        files.write_atomic(tmp_path / "private.json", "x", mode=0o600)
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o666 & ~mask
    assert (tmp_path / "private.json").stat().st_mode & 0o777 == 0o600 & ~mask


def test_create_new_refuses_an_existing_name_even_a_dangling_symlink(tmp_path):
    os.symlink(tmp_path / "nowhere", tmp_path / "spec.yaml")
    with pytest.raises(FileExistsError):
        files.create_new(tmp_path / "spec.yaml", "x")
    assert not (tmp_path / "nowhere").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["spec.yaml"]
    files.create_new(tmp_path / "new.yaml", "y")
    assert (tmp_path / "new.yaml").read_text() == "y"


def test_examples_copy_never_writes_through_a_symlink(tmp_path):
    victim = plant(tmp_path, "example")
    work = tmp_path / "work"
    work.mkdir()
    os.symlink(victim, work / "paper_second_order.yaml")
    res = fogen_cli("examples", "paper_second_order", cwd=work)
    assert res.returncode == 2 and "already exists" in one_error_line(res.stderr)
    assert victim.read_text() == "precious\n"


def test_no_writer_outside_fogen_core_files():
    """Every file written by the package goes through fogen.core.files (the build folder:
    fogen.codegen.output; scratch folders the process made itself: the compile cache and
    the size report)."""
    import re

    allowed = {"core/files.py", "codegen/output.py", "toolchain/cbuild.py", "checks/report.py"}
    writes = re.compile(r"\bopen\([^)]*['\"][wax]|\.write_text\(|\.write_bytes\(|\.savefig\(|\.to_parquet\(|"
                        r"\.to_csv\(|\bwrite_table\(")
    found = []
    for path in sorted((ROOT / "fogen").rglob("*.py")):
        rel = path.relative_to(ROOT / "fogen").as_posix()
        for k, line in enumerate(path.read_text().splitlines(), 1):
            through_helper = "replace_atomically(" in line or "replace_together(" in line
            if writes.search(line) and rel not in allowed and not through_helper:
                found.append(f"{rel}:{k}: {line.strip()}")
    assert not found, "\n".join(found)


# --- simulate (items 9, 10) -------------------------------------------------------------

@pytest.fixture(scope="module")
def result():
    return fogen.simulate(SPEC_PATH, t_end=0.3).raw


def test_simulate_outputs_replace_planted_symlinks(result, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    names = [f"{result.name}.csv", f"{result.name}.csv.json", f"{result.name}_states.png",
             f"{result.name}_control.png"]
    victims = {name: plant(tmp_path, name) for name in names}
    for name, victim in victims.items():
        os.symlink(victim, out / name)
    write_csv(result, out / f"{result.name}.csv")
    plot(result, out)
    for name, victim in victims.items():
        assert victim.read_text() == "precious\n", name
        assert not (out / name).is_symlink() and (out / name).stat().st_size > 0
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("failing", [1, 2], ids=["csv", "sidecar"])
def test_simulate_on_a_full_disk_keeps_the_previous_csv_and_sidecar(result, tmp_path, monkeypatch, failing):
    csv_path = write_csv(result, tmp_path / "run.csv")
    before = csv_path.read_bytes(), sidecar_path(csv_path).read_bytes()
    longer = fogen.simulate(SPEC_PATH, t_end=0.6).raw
    opened = fill_disk(monkeypatch, on=failing)
    with pytest.raises(OSError, match="No space left"):
        write_csv(longer, csv_path)
    assert (csv_path.read_bytes(), sidecar_path(csv_path).read_bytes()) == before
    assert len(opened) == failing and not any(os.path.exists(p) for p in opened)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.csv.json"]


def test_cli_simulate_on_a_full_disk_is_one_line_and_keeps_the_old_run(tmp_path, monkeypatch, capsys):
    from fogen.cli import main

    out = tmp_path / "out"
    assert main(["simulate", str(SPEC_PATH), "-o", str(out), "--t-end", "0.3", "--no-plots", "-q"]) == 0
    csv_path = out / "paper_second_order_tracking.csv"
    before = csv_path.read_bytes(), sidecar_path(csv_path).read_bytes()
    capsys.readouterr()
    fill_disk(monkeypatch)
    code = main(["simulate", str(SPEC_PATH), "-o", str(out), "--t-end", "0.6", "--no-plots", "-q"])
    line = one_error_line(capsys.readouterr().err)
    assert code == 2 and "No space left on device" in line and str(out) in line
    assert (csv_path.read_bytes(), sidecar_path(csv_path).read_bytes()) == before
    assert sorted(p.name for p in out.iterdir()) == [csv_path.name, f"{csv_path.name}.json"]


# --- sweep and tune folders (items 9, 12, 13) -------------------------------------------

SWEEP = """\
sampling: random
N: 2
seed: 3
t_end: 0.3
metrics: [z1_last_quarter, sup_u]
parameters:
  theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}
"""

SPACE = """\
seed: 1
t_end: 0.3
search:
  eta: {low: 1, high: 8, log: true}
"""


def sweep_config():
    from fogen.frontend.spec import load_spec
    from fogen.sweep.config import parse_sweep

    return parse_sweep(SWEEP, load_spec(SPEC_PATH), "sweep.yaml")


def space_config(text: str = SPACE):
    from fogen.frontend.spec import load_spec
    from fogen.sweep.config import parse_space

    return parse_space(text, load_spec(SPEC_PATH), "space.yaml")


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    pytest.importorskip("pyarrow")
    from fogen.sweep.executors import InlineExecutor
    from fogen.sweep.run import run_sweep

    out = tmp_path_factory.mktemp("sweep") / "out"
    run_sweep(SPEC_PATH, sweep_config(), out, InlineExecutor(), progress=False)
    return out


def test_resumed_sweep_replaces_planted_symlinks(swept, tmp_path):
    from fogen.sweep.executors import InlineExecutor
    from fogen.sweep.run import run_sweep

    out = tmp_path / "out"
    shutil.copytree(swept, out)
    (out / "results.parquet").unlink()                          # so that the resumed run writes again
    victims = {}
    for name in ("summary.md", "plots/histograms.png", "plots/vs_sup_u.png"):
        victims[name] = plant(tmp_path, name.replace("/", "_"))
        (out / name).unlink()
        os.symlink(victims[name], out / name)
    outcome = run_sweep(SPEC_PATH, sweep_config(), out, InlineExecutor(), resume=True, progress=False)
    assert outcome.evaluated == 0 and out / "summary.md" in outcome.written
    for name, victim in victims.items():
        assert victim.read_text() == "precious\n", name
        assert not (out / name).is_symlink() and (out / name).stat().st_size > 0


@pytest.mark.parametrize("content", ["summary.md", "plots", "notes.txt"])
def test_sweep_into_a_folder_that_is_not_a_sweep_is_refused(tmp_path, content):
    pytest.importorskip("pyarrow")
    out = tmp_path / "project"
    (out / content).parent.mkdir(parents=True, exist_ok=True)
    (out / content).mkdir() if content == "plots" else (out / content).write_text("mine\n")
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    over = tmp_path / "sweep.yaml"
    over.write_text(SWEEP)
    for extra in ((), ("--resume",)):
        res = fogen_cli("sweep", SPEC_PATH, "--over", over, "-o", out, "--workers", 1, *extra, cwd=tmp_path)
        assert res.returncode == 2 and "not a fogen sweep folder" in one_error_line(res.stderr)
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before


def _tune(out, space=None, trials: int = 1):
    from fogen.sweep.executors import InlineExecutor
    from fogen.sweep.tune import run_tune

    return run_tune(SPEC_PATH, space or space_config(), trials, out, InlineExecutor(), plots=False, progress=False)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    pytest.importorskip("optuna")
    out = tmp_path_factory.mktemp("tune") / "out"
    _tune(out)
    return out


def test_tune_folder_is_marked_and_a_second_tune_of_another_spec_is_refused(tuned, tmp_path):
    marker = json.loads((tuned / "tune.json").read_text())
    assert marker["kind"] == "fogen tune" and marker["study"] == "fogen-tune-paper_second_order_tracking"
    out = tmp_path / "out"
    shutil.copytree(tuned, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    other = tmp_path / "other.yaml"
    other.write_text(SPEC_PATH.read_text().replace("name: paper_second_order_tracking", "name: other_plant"))
    space = tmp_path / "space.yaml"
    space.write_text(SPACE)
    res = fogen_cli("tune", other, "--space", space, "--trials", 2, "-o", out, "--workers", 1, cwd=tmp_path)
    assert res.returncode == 2 and "another spec" in one_error_line(res.stderr)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before          # best.yaml, trials.csv kept


def test_resumed_tune_replaces_planted_symlinks(tuned, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(tuned, out)
    victims = {}
    for name in ("best.yaml", "trials.csv"):
        victims[name] = plant(tmp_path, name)
        (out / name).unlink()
        os.symlink(victims[name], out / name)
    outcome = _tune(out, trials=2)
    assert outcome.run_now == 1
    for name, victim in victims.items():
        assert victim.read_text() == "precious\n" and not (out / name).is_symlink()
    assert "Tuned by `fogen tune`" in (out / "best.yaml").read_text()


def _foreign_sqlite(path):
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE mine (a INTEGER)")
        db.execute("INSERT INTO mine VALUES (42)")
    db.close()


@pytest.mark.parametrize("marked", [False, True], ids=["alone", "beside-a-marker"])
def test_a_foreign_study_db_is_refused_and_not_modified(tuned, tmp_path, marked):
    out = tmp_path / "out"
    out.mkdir()
    if marked:
        shutil.copy(tuned / "tune.json", out / "tune.json")
    _foreign_sqlite(out / "study.db")
    before = (out / "study.db").read_bytes()
    with pytest.raises(FogenError, match="not a fogen tune folder" if not marked else "not an optuna study"):
        _tune(out)
    assert (out / "study.db").read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == (["study.db", "tune.json"] if marked else ["study.db"])


def test_optuna_database_of_another_study_is_refused_and_not_modified(tuned, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(tuned, out)
    with sqlite3.connect(out / "study.db") as db:
        db.execute("UPDATE studies SET study_name = 'someone-elses-study'")
    db.close()
    before = (out / "study.db").read_bytes()
    with pytest.raises(FogenError, match="someone-elses-study"):
        _tune(out, trials=2)
    assert (out / "study.db").read_bytes() == before


def test_resume_runs_the_failed_cases_again(tmp_path):
    """Issue 17 item 13: a sweep whose cases all failed (no working compiler) stored error
    rows that --resume never retried. Now the resumed run runs them again and their new
    rows replace the errors."""
    pytest.importorskip("pyarrow")
    from fogen.sweep.results import read_records

    over = tmp_path / "sweep.yaml"
    over.write_text(SWEEP)
    out = tmp_path / "out"
    broken = fogen_cli("sweep", SPEC_PATH, "--over", over, "-o", out, "--workers", 1, "--no-plots",
                       env=dict(os.environ, CC="/bin/false"), cwd=tmp_path)
    assert broken.returncode == 1, broken.stderr
    assert [r["status"] for r in read_records(out / "results.parquet")] == ["error", "error"]
    fixed = fogen_cli("sweep", SPEC_PATH, "--over", over, "-o", out, "--workers", 1, "--no-plots", "--resume",
                      cwd=tmp_path)
    assert fixed.returncode == 0, fixed.stderr
    assert "(0 resumed, 2 run, 2 of them again after an error)" in fixed.stderr
    assert [r["status"] for r in read_records(out / "results.parquet")] == ["ok", "ok"]
    parts = [r["status"] for p in sorted((out / "rows").glob("part-*.parquet")) for r in read_records(p)]
    assert sorted(parts) == ["error", "error", "ok", "ok"]         # the error rows stay in their part
    again = fogen_cli("sweep", SPEC_PATH, "--over", over, "-o", out, "--workers", 1, "--no-plots", "--resume",
                      cwd=tmp_path)
    assert again.returncode == 0 and "(2 resumed, 0 run)" in again.stderr and "nothing left to run" in again.stderr

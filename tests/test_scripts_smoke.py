"""Every script in scripts/ and every benchmark in benchmarks/ runs: each Python one has a
main() that the `__main__` block calls and a `--smoke` mode of seconds, the shell script a
main function and `--smoke` too, and this file runs every --smoke in its own process (a
benchmark that cannot start is a defect found only when someone needs the numbers).

The benchmarks of `make bench` run through `benchmarks/report.py --smoke`, which runs each
one's --smoke the way `make bench` runs it (its own process, what it prints kept) and fails
when one fails; the others run on their own, two at a time. scripts/demo.py's --smoke runs in
tests/test_demo.py, which also checks what it writes.
"""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from support.helpers import JOBS, ROOT

PYTHON_SCRIPTS = sorted([*(ROOT / "benchmarks").glob("*.py"), *(ROOT / "scripts").glob("*.py")])
SHELL_SCRIPTS = sorted((ROOT / "scripts").glob("*.sh"))
REPORT = ROOT / "benchmarks" / "report.py"
ELSEWHERE = {ROOT / "scripts" / "demo.py": ROOT / "tests" / "test_demo.py"}   # script -> the test running its --smoke
TIMEOUT = 600


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _report_benches() -> list[Path]:
    spec = importlib.util.spec_from_file_location("fogen_bench_report", REPORT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module          # dataclasses look their module up while the class is made
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules[spec.name]
    return [ROOT / "benchmarks" / b.script for b in module.BENCHES]


def _own_runs() -> list[Path]:
    """The scripts this file runs on their own: not run by report.py, not by another test."""
    through_report = set(_report_benches())
    return [p for p in PYTHON_SCRIPTS + SHELL_SCRIPTS if p not in through_report and p not in ELSEWHERE]


def _command(path: Path) -> list[str]:
    return (["sh"] if path.suffix == ".sh" else [sys.executable]) + [str(path), "--smoke"]


@pytest.fixture(scope="module")
def smoke_runs(tmp_path_factory):
    """Every --smoke of _own_runs(), JOBS at a time: path -> (CompletedProcess, seconds)."""
    def one(path: Path):
        cwd = tmp_path_factory.mktemp(path.stem)          # anything a script writes by default lands here
        t0 = time.perf_counter()
        proc = subprocess.run(_command(path), cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT,
                              stdin=subprocess.DEVNULL)
        return path, (proc, time.perf_counter() - t0)

    with ThreadPoolExecutor(JOBS) as pool:
        return dict(pool.map(one, _own_runs()))


def test_there_are_scripts_and_benchmarks():
    assert len(PYTHON_SCRIPTS) >= 15 and SHELL_SCRIPTS
    assert REPORT in _own_runs() and len(_report_benches()) >= 5


@pytest.mark.parametrize("path", PYTHON_SCRIPTS, ids=_rel)
def test_python_script_has_main_and_smoke(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    mains = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "main"]
    assert mains, f"{_rel(path)}: no top-level main()"
    guard = [n for n in tree.body if isinstance(n, ast.If) and "__main__" in ast.unparse(n.test)]
    assert guard and "main(" in ast.unparse(guard[-1]), f"{_rel(path)}: the __main__ block does not call main()"
    assert any(isinstance(n, ast.Constant) and n.value == "--smoke" for n in ast.walk(tree)), \
        f"{_rel(path)}: no --smoke option"


@pytest.mark.parametrize("path", SHELL_SCRIPTS, ids=_rel)
def test_shell_script_has_main_and_smoke(path):
    text = path.read_text(encoding="utf-8")
    assert "main() {" in text and 'main "$@"' in text and "--smoke" in text, _rel(path)


@pytest.mark.parametrize("path", sorted(ELSEWHERE), ids=_rel)
def test_smoke_run_elsewhere(path):
    test = ELSEWHERE[path].read_text(encoding="utf-8")
    assert f'"{path.name}"' in test and '"--smoke"' in test, f"{_rel(ELSEWHERE[path])} does not run {_rel(path)} --smoke"


@pytest.mark.parametrize("path", _own_runs(), ids=_rel)
def test_smoke(path, smoke_runs):
    proc, seconds = smoke_runs[path]
    assert proc.returncode == 0, f"{_rel(path)} --smoke: exit {proc.returncode} after {seconds:.0f} s\n" \
                                 f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    if path == REPORT:          # progress on stderr, the tables into a temporary file
        assert proc.stderr.count(": done in ") == len(_report_benches()) and "[bench] wrote " in proc.stderr, \
            proc.stderr[-3000:]
    else:
        assert proc.stdout.strip(), f"{_rel(path)} --smoke printed nothing"

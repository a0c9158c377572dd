"""Every script in benchmarks/ loads: its imports resolve from a fresh process (the
benchmarks measure, they are not tests, but a benchmark that cannot start is a defect
found only when someone needs the numbers). Only the module level runs, not main()."""

import subprocess
import sys

import pytest

from support.helpers import ROOT

SCRIPTS = sorted((ROOT / "benchmarks").glob("*.py"))


def test_there_are_benchmarks():
    assert len(SCRIPTS) >= 5


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_benchmark_script_loads(script):
    code = f"import runpy; runpy.run_path({str(script)!r}, run_name='benchmark_load_check')"
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]

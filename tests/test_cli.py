"""The command line as a user and a CI job see it."""

import os
import subprocess
import sys

import pytest
from support.helpers import EXAMPLES, ROOT


GOOD = EXAMPLES / "paper_second_order.yaml"


def fogen(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "fogen", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=600)


def test_build_writes_then_is_up_to_date(tmp_path):
    first = fogen("build", GOOD, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    out = tmp_path / "generated" / "paper_second_order"
    assert sorted(p.name for p in out.iterdir()) == ["CMakeLists.txt", "Makefile", "arm-none-eabi.cmake",
                                                   "main_paper_second_order.c", "paper_second_order.c",
                                                   "paper_second_order.h", "paper_second_order.json"]
    assert "wrote" in first.stdout and "control_law" in first.stdout
    second = fogen("build", GOOD, cwd=tmp_path)
    assert second.returncode == 0 and "up to date" in second.stdout and "nothing derived" in second.stdout
    assert "deriving" not in second.stderr


def test_generated_makefile_builds(tmp_path):
    assert fogen("build", GOOD, "-o", tmp_path / "out", cwd=tmp_path).returncode == 0
    make = subprocess.run(["make", "-C", str(tmp_path / "out")], capture_output=True, text=True)
    assert make.returncode == 0, make.stderr
    assert (tmp_path / "out" / "paper_second_order.o").exists()


def test_verify_prints_three_checks(tmp_path):
    res = fogen("verify", GOOD, "--points", 100, cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.count("ok  ") == 3 and "all checks passed" in res.stdout


def test_show_text_and_latex(tmp_path):
    text = fogen("show", GOOD, cwd=tmp_path)
    assert text.returncode == 0 and "## Step 2" in text.stdout and "u = " in text.stdout
    latex = fogen("show", GOOD, "--latex", cwd=tmp_path)
    assert latex.returncode == 0 and latex.stdout.startswith(r"\begin{align*}")


BAD_SPECS = {
    "syntax": ("name: x\nalpha: [0.5\n", "bad.yaml:"),
    "alpha": (GOOD.read_text().replace("alpha: 0.95", "alpha: 1.5"), "alpha"),
    "strict_feedback": (GOOD.read_text().replace('"-0.4*x1**2"', '"-0.4*x2**2"'), "phi[0][0]"),
    "code_injection": (GOOD.read_text().replace('"-0.4*x1**2"', "\"__import__('os').system('touch pwned')\""),
                       "phi[0][0]"),
}


@pytest.mark.parametrize("case", BAD_SPECS)
def test_bad_spec_one_line_exit_2_nothing_written(tmp_path, case):
    text, needle = BAD_SPECS[case]
    spec = tmp_path / "bad.yaml"
    spec.write_text(text)
    for cmd in ("build", "verify", "show"):
        res = fogen(cmd, spec, cwd=tmp_path)
        assert res.returncode == 2, (cmd, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
        assert "bad.yaml" in lines[0] and needle in lines[0], lines[0]
    assert not (tmp_path / "generated").exists()
    assert not (tmp_path / "pwned").exists()


def test_missing_file(tmp_path):
    res = fogen("build", tmp_path / "nope.yaml", cwd=tmp_path)
    assert res.returncode == 2 and "nope.yaml" in res.stderr and "Traceback" not in res.stderr


def test_simulate_writes_csv_plots_and_summary(tmp_path):
    res = fogen("simulate", GOOD, "--t-end", 2, "-o", tmp_path / "run", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    names = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert "paper_second_order.csv" in names
    assert {f"paper_second_order_{k}.png" for k in ("states", "errors", "control", "estimates")} <= set(names)
    for png in (tmp_path / "run").glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "final |z1|" in res.stdout and "sup |u|" in res.stdout and "wall time" in res.stdout


def test_simulate_uncontrolled_divergence_exit_3(tmp_path):
    res = fogen("simulate", GOOD, "--uncontrolled", "--no-plots", "-o", tmp_path / "run", cwd=tmp_path)
    assert res.returncode == 3, res.stderr
    assert "STOPPED" in res.stdout and "diverged" in res.stdout and "at t = " in res.stdout
    header = (tmp_path / "run" / "paper_second_order_uncontrolled.csv").read_text().splitlines()
    assert header[0].startswith("t,x1,x2,u,r,dr,d,z1,z2,alpha1,") and len(header) > 100

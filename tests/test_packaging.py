"""fogen works outside its checkout: the sdist holds what the repository
holds, the wheel built from it holds the package with its templates and
examples, and an installed wheel builds, verifies and simulates from an
empty folder (issue 10)."""

from __future__ import annotations

import os
import shutil
import site
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

from support.helpers import run

ROOT = Path(__file__).resolve().parents[1]
SKIP_COPY = shutil.ignore_patterns(".venv", ".git", "build", "dist", "*.egg-info", "__pycache__", "out",
                                   ".pytest_cache", ".hypothesis", "*.so", "*.o")


def tracked_files() -> list[str] | None:
    """The repository's tracked files (None outside a git checkout, e.g. in an unpacked sdist)."""
    if not (ROOT / ".git").exists() or shutil.which("git") is None:
        return None
    proc = run(["git", "-C", ROOT, "ls-files"])
    return proc.stdout.split() if proc.returncode == 0 else None


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    """sdist, then the wheel built from the unpacked sdist (what `python -m build` does)."""
    tmp = tmp_path_factory.mktemp("dist")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=SKIP_COPY)
    out = tmp / "out"
    proc = run([sys.executable, "-m", "build", "--no-isolation", "--outdir", out, src])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out


def sdist_names(dist: Path) -> set[str]:
    (path,) = dist.glob("fogen-*.tar.gz")
    with tarfile.open(path) as tar:
        return {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}


def wheel_names(dist: Path) -> set[str]:
    (path,) = dist.glob("fogen-*.whl")
    with zipfile.ZipFile(path) as whl:
        return set(whl.namelist())


def test_sdist_holds_the_repository(dist):
    names = sdist_names(dist)
    for required in ("LICENSE", "README.md", "Makefile", "MANIFEST.in", "setup.py", "pyproject.toml", ".ci/run",
                     "tests/conftest.py", "docs/method.md"):
        assert required in names
    for folder in ("templates", "examples", "generated", "tests"):
        files = [p.relative_to(ROOT).as_posix() for p in (ROOT / folder).rglob("*")
                 if p.is_file() and "__pycache__" not in p.parts]
        assert files and set(files) <= names, sorted(set(files) - names)
    tracked = tracked_files()
    if tracked is not None:
        missing = sorted(set(tracked) - names - {".gitignore"})
        assert not missing, f"tracked but not in the sdist: {missing}"


def test_wheel_holds_package_templates_examples(dist):
    names = wheel_names(dist)
    package = {p.relative_to(ROOT).as_posix() for p in (ROOT / "fogen").rglob("*.py")}
    assert package <= names, sorted(package - names)
    templates = {f"fogen/templates/{p.relative_to(ROOT / 'templates').as_posix()}"
                 for p in (ROOT / "templates").rglob("*.j2")}
    examples = {f"fogen/examples/{p.name}" for p in (ROOT / "examples").glob("*.yaml")}
    assert templates and templates <= names
    assert examples and examples <= names
    assert "fogen/py.typed" in names                          # PEP 561: the package is typed
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert not any(n.startswith(("tests/", "generated/", "templates/", "examples/")) for n in names)


@pytest.fixture(scope="module")
def installed(dist, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed (--no-deps); the dependencies come from this
    interpreter's site-packages through a .pth file (paths only: its .pth files, such as an
    editable install's finder, are not run)."""
    venv = tmp_path_factory.mktemp("venv") / "env"
    proc = run([sys.executable, "-m", "venv", "--without-pip", venv])
    assert proc.returncode == 0, proc.stderr
    python = venv / "bin" / "python"
    purelib = run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip()
    deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
    Path(purelib, "_fogen_test_dependencies.pth").write_text("\n".join(deps) + "\n")
    (wheel,) = dist.glob("fogen-*.whl")
    proc = run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index",
                "--disable-pip-version-check", "-q", wheel])
    assert proc.returncode == 0, proc.stderr
    return venv


def clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSAFEPATH")}


def test_installed_wheel_works_from_an_empty_folder(installed, tmp_path):
    work = tmp_path / "empty"
    work.mkdir()
    assert ROOT not in work.parents
    bin_dir = installed / "bin"
    env = clean_env()

    where = run([bin_dir / "python", "-c",
                 "import fogen, fogen.core.resources as r; print(fogen.__file__); print(r.templates_dir()); "
                 "print(r.examples_dir())"], cwd=work, env=env)
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():                       # the wheel's copy, not the checkout
        assert Path(line).resolve().is_relative_to(installed.resolve()), where.stdout
        assert not Path(line).resolve().is_relative_to(ROOT)

    fogen = bin_dir / "fogen"
    simulate = [fogen, "simulate", "paper_second_order.yaml", "--t-end", "1", "--no-plots"]
    if "--mode" in run([fogen, "simulate", "--help"], cwd=work, env=env).stdout:
        simulate += ["--mode", "joint"]
    for cmd in ([fogen, "examples", "paper_second_order"],
                [fogen, "build", "paper_second_order.yaml"],
                [fogen, "verify", "paper_second_order.yaml", "--points", "5"],
                simulate):
        proc = run(cmd, cwd=work, env=env)
        assert proc.returncode == 0, f"{cmd}: {proc.stdout}\n{proc.stderr}"
    assert (work / "paper_second_order.yaml").read_text() == (ROOT / "examples" / "paper_second_order.yaml").read_text()
    assert (work / "generated" / "paper_second_order" / "paper_second_order.c").is_file()
    assert list((work / "out").rglob("*.csv"))

    again = run([fogen, "examples", "paper_second_order"], cwd=work, env=env)
    assert again.returncode == 2 and again.stderr.count("\n") == 1 and "already exists" in again.stderr


def test_readme_python_example_runs_from_an_empty_folder_on_the_wheel(installed, tmp_path):
    """Issue 17: the README's example read examples/ relative to the checkout."""
    import re

    block = re.search(r"## Python API.*?```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    work = tmp_path / "empty"
    work.mkdir()
    proc = run([installed / "bin" / "python", "-c", block.group(1)], cwd=work, env=clean_env())
    assert proc.returncode == 0, proc.stderr
    assert (work / "out" / "api" / "states.png").is_file()


def test_editable_checkout_finds_the_top_level_folders():
    from fogen.core.resources import examples_dir, templates_dir
    import fogen

    if not Path(fogen.__file__).resolve().is_relative_to(ROOT):
        pytest.skip("fogen is not imported from this checkout")
    assert templates_dir() == ROOT / "templates"
    assert examples_dir() == ROOT / "examples"


"""The output folder's record: `fogen build --check`, the up-to-date skip that looks at every
file, and build never replacing a file fogen did not write."""

import json
import os
import subprocess
import sys

import pytest

from support.helpers import EXAMPLES, ROOT
from fogen.codegen.output import differences, seal, text_sha256

GOOD = EXAMPLES / "paper_second_order.yaml"
NAME = "paper_second_order"


def fogen(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "fogen", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=600)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("build") / "out"
    res = fogen("build", "-q", GOOD, "-o", out, cwd=out.parent)
    assert res.returncode == 0, res.stderr
    return out


def _copy(src, dst):
    dst.mkdir()
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


def _snapshot(folder):
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.iterdir())}


def test_manifest_records_every_file_and_itself(built):
    manifest = json.loads((built / f"{NAME}.json").read_text())
    files = sorted(p.name for p in built.iterdir() if p.name != f"{NAME}.json")
    assert sorted(manifest["file_sha256"]) == files
    for name, digest in manifest["file_sha256"].items():
        assert text_sha256((built / name).read_text()) == digest
    assert differences(built, NAME, manifest["build_hash"]) == []
    # the self-checksum: seal() of the record without it gives the same text
    unsealed = dict(manifest, sha256="")
    del unsealed["file_sha256"]
    assert seal(json.dumps(unsealed), {n: (built / n).read_text() for n in files}) == (built / f"{NAME}.json").read_text()


def test_check_passes_on_an_intact_folder_and_writes_nothing(built, tmp_path):
    before = _snapshot(built)
    res = fogen("build", "--check", GOOD, "-o", built, cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "up to date" in res.stdout and "deriving" not in res.stderr
    assert _snapshot(built) == before


@pytest.mark.parametrize("damage", ["edit", "empty", "delete", "manifest"])
def test_check_lists_what_differs(built, tmp_path, damage):
    out = _copy(built, tmp_path / "out")
    target = {"edit": f"{NAME}.c", "empty": "Makefile", "delete": f"{NAME}.h", "manifest": f"{NAME}.json"}[damage]
    path = out / target
    if damage == "edit":
        path.write_text(path.read_text().replace("paper_second_order_control_law", "my_law", 1))
    elif damage == "empty":
        path.write_text("")
    elif damage == "delete":
        path.unlink()
    else:
        path.write_text(path.read_text().replace('"alpha": 0.95', '"alpha": 0.5'))
    before = _snapshot(out)
    res = fogen("build", "--check", GOOD, "-o", out, cwd=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    listed = [line.split(": ", 1)[1].split(" ")[0] for line in res.stdout.splitlines()
              if line.startswith(("edited:", "missing:", "differs:"))]
    assert listed == [target]
    assert _snapshot(out) == before
    # a plain build notices the damage too and writes exactly that file again
    again = fogen("build", "-q", GOOD, "-o", out, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert f"wrote {out / target}" in again.stdout and again.stdout.count("wrote ") == 1
    assert fogen("build", "--check", GOOD, "-o", out, cwd=tmp_path).returncode == 0


def test_check_after_a_spec_change_lists_the_files_that_would_change(built, tmp_path):
    spec = tmp_path / "plant.yaml"
    spec.write_text(GOOD.read_text().replace("c: [30, 1]", "c: [31, 1]"))
    assert "c: [31, 1]" in spec.read_text()
    out = _copy(built, tmp_path / "out")
    res = fogen("build", "--check", "--json", spec, "-o", out, cwd=tmp_path)
    assert res.returncode == 1
    summary = json.loads(res.stdout)
    assert summary["status"] == "differs" and summary["up_to_date"] is False
    changed = {d["file"] for d in summary["differences"]}
    assert {f"{NAME}.c", f"{NAME}.h", f"{NAME}.json"} <= changed


def test_check_of_a_missing_folder_lists_every_file(tmp_path):
    res = fogen("build", "--check", GOOD, "-o", tmp_path / "nothing", cwd=tmp_path)
    assert res.returncode == 1 and res.stdout.count("missing:") == 7
    assert not (tmp_path / "nothing").exists()


@pytest.mark.parametrize("foreign", ["Makefile", "CMakeLists.txt"])
def test_build_refuses_to_replace_a_file_fogen_did_not_write(tmp_path, foreign):
    project = tmp_path / "project"
    project.mkdir()
    (project / foreign).write_text("all:\n\techo the project's own\n")
    res = fogen("build", "-q", GOOD, "-o", project, cwd=tmp_path)
    assert res.returncode == 2 and "not written by fogen" in res.stderr and foreign in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) <= 3
    assert sorted(p.name for p in project.iterdir()) == [foreign]
    assert "project's own" in (project / foreign).read_text()
    forced = fogen("build", "-q", "--force", GOOD, "-o", project, cwd=tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert "Generated by fogen" in (project / foreign).read_text()


def test_build_replaces_a_symlink_instead_of_writing_through_it(built, tmp_path):
    out = _copy(built, tmp_path / "out")
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    (out / "Makefile").unlink()
    os.symlink(victim, out / "Makefile")
    res = fogen("build", "-q", "--force", GOOD, "-o", out, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert victim.read_text() == "precious\n"
    assert not (out / "Makefile").is_symlink() and "Generated by fogen" in (out / "Makefile").read_text()

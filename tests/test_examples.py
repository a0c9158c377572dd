"""`fogen examples`: lists every bundled spec with its one-line description,
copies one to the current folder, never overwrites, one-line errors."""

from __future__ import annotations

import sys

from fogen.core.examples import describe, examples
from fogen.core.resources import examples_dir
from support.helpers import EXAMPLES, run

FOGEN = [sys.executable, "-m", "fogen.cli"]


def test_every_bundled_spec_is_listed_with_a_description():
    listed = examples()
    assert [e.name for e in listed] == sorted(p.stem for p in EXAMPLES.glob("*.yaml"))
    assert examples_dir() == EXAMPLES
    for e in listed:
        assert e.description and "\n" not in e.description and not e.description.startswith("#")
    proc = run([*FOGEN, "examples"])
    assert proc.returncode == 0
    lines = proc.stdout.splitlines()
    assert len(lines) == len(listed)
    for line, e in zip(lines, listed):
        assert line.split()[0] == e.name and line.endswith(e.description)


def test_describe_takes_the_first_sentence_of_the_leading_comment():
    text = "# A plant of order two, with a gain. More detail here.\n#   D^a x1 = x2\nname: p\n"
    assert describe(text) == "A plant of order two, with a gain."
    assert describe("# First line\n# continues here.\n#\n# other paragraph\n") == "First line continues here."
    assert describe("# Sweep of it (a.yaml):\n#   fogen sweep ...\n") == "Sweep of it (a.yaml)"
    assert describe("name: p\n# late comment\n") == ""


def test_copy_then_refuse_to_overwrite(tmp_path):
    proc = run([*FOGEN, "examples", "first_order"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    copied = tmp_path / "first_order.yaml"
    assert copied.read_text() == (EXAMPLES / "first_order.yaml").read_text()
    copied.write_text("# mine\n")
    proc = run([*FOGEN, "examples", "first_order.yaml"], cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "already exists" in proc.stderr and "Traceback" not in proc.stderr
    assert copied.read_text() == "# mine\n"


def test_unknown_example_is_one_line_exit_2(tmp_path):
    proc = run([*FOGEN, "examples", "no_such_plant"], cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "no example 'no_such_plant'" in proc.stderr
    assert "chua_hartley" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_unwritable_folder_is_one_line_exit_2(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    (locked / "first_order.yaml").mkdir()            # a folder in the way: cannot be created as a file
    proc = run([*FOGEN, "examples", "first_order"], cwd=locked)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr

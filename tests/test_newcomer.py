"""Issue 17, section 6: edges a newcomer hits (the README example from any folder is
tests/test_api.py and tests/test_packaging.py; the float example's arithmetic
tests/test_cmake.py; the size table tests/test_size_table.py)."""

from __future__ import annotations

import importlib.util
import sys

import pytest

from fogen.core.errors import FogenError, SpecError
from fogen.core.examples import FILE_KINDS, examples, file_kind
from fogen.frontend.spec import load_spec
from support.helpers import EXAMPLES, run

FOGEN = [sys.executable, "-m", "fogen.cli"]
KIND_OF = {"paper_second_order_sweep": "sweep config", "paper_second_order_space": "tuning space"}


def test_examples_say_what_each_file_is(tmp_path):
    listed = {e.name: e.kind.name for e in examples()}
    assert listed == {p.stem: KIND_OF.get(p.stem, "spec") for p in EXAMPLES.glob("*.yaml")}
    proc = run([*FOGEN, "examples"])
    assert proc.returncode == 0
    for line in proc.stdout.splitlines():
        name, rest = line.split(maxsplit=1)
        assert rest.startswith(listed[name] + "  "), line
    copied = run([*FOGEN, "examples", "paper_second_order_sweep"], cwd=tmp_path)
    assert copied.returncode == 0
    assert "(a sweep config: fogen sweep SPEC --over paper_second_order_sweep.yaml)" in copied.stdout


@pytest.mark.parametrize("name,kind", [("paper_second_order_sweep", "sweep config"),
                                       ("paper_second_order_space", "tuning space")])
def test_build_of_a_sweep_or_space_file_says_what_it_is(name, kind, tmp_path):
    proc = run([*FOGEN, "build", EXAMPLES / f"{name}.yaml", "-o", tmp_path / "out"])
    line = proc.stderr.strip()
    assert proc.returncode == 2 and "\n" not in line and "unknown key" not in line, proc.stderr
    assert f"this is a {kind}" in line and "not a spec" in line and f"{name}.yaml:" in line
    assert not (tmp_path / "out").exists()


def test_a_spec_given_as_sweep_or_space_is_named_as_such():
    pytest.importorskip("pyarrow")
    from fogen.sweep.config import load_space, load_sweep

    spec = load_spec(EXAMPLES / "paper_second_order_sampled.yaml")
    for loader, expected in ((load_sweep, "not a sweep config"), (load_space, "not a tuning space")):
        with pytest.raises(SpecError, match=f"this is a spec .*{expected}"):
            loader(EXAMPLES / "paper_second_order.yaml", spec)
    with pytest.raises(SpecError, match="this is a tuning space .*not a sweep config"):
        load_sweep(EXAMPLES / "paper_second_order_space.yaml", spec)


def test_file_kinds_are_told_by_their_keys():
    assert file_kind({"name": "p", "phi": []}).name == "spec"
    assert file_kind({"sampling": "lhs"}).name == "sweep config"
    assert file_kind({"search": {}}).name == "tuning space"
    assert file_kind({"other": 1}) is None and file_kind([1]) is None
    assert len({k.key for k in FILE_KINDS}) == len(FILE_KINDS)


@pytest.mark.parametrize("command,needs", [("sweep", "pyarrow"), ("tune", "optuna")])
def test_a_missing_sweep_extra_lists_every_missing_package(monkeypatch, command, needs):
    from fogen.sweep import command as commands

    real = importlib.util.find_spec
    gone = {"dask", "distributed", "optuna", "pyarrow"}
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name in gone else real(name, *a))
    with pytest.raises(FogenError) as info:
        commands._require(needs)
    message = str(info.value)
    assert "pip install 'fogen[sweep]'" in message
    assert message.endswith("missing: dask, distributed, optuna, pyarrow"), message
    gone = {"optuna"}                     # only what is missing is listed
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name in gone else real(name, *a))
    commands._require("pyarrow")
    with pytest.raises(FogenError, match="missing: optuna$"):
        commands._require("optuna")

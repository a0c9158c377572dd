"""What fogen writes (issue 8 item 10): build folders follow the umask, a build
is written all or none, divergence plots show the run before the blow-up."""

from __future__ import annotations

import dataclasses
import os
import stat
from pathlib import Path

import numpy as np
import pytest

import fogen.codegen.emit as emit_module
from fogen.codegen.emit import EmittedCode, write
from fogen.core.errors import FogenError
from fogen.simulation.simulate import SimulationResult, plot

HEADER = "demo.h"


def _code(version: str) -> EmittedCode:
    files = {HEADER: f"/* Build {version} */\n", "demo.c": f"// c {version}\n", "Makefile": f"# {version}\n",
             "demo.json": f'{{"v": "{version}"}}\n'}
    return EmittedCode("demo", "double", version, files, ())


@pytest.fixture
def umask():
    def set_mask(mask: int) -> None:
        os.umask(mask)
    old = os.umask(0o022)
    os.umask(old)
    yield set_mask
    os.umask(old)


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_a_new_build_folder_follows_the_umask(tmp_path, umask, mask):
    umask(mask)
    out = tmp_path / "gen" / "demo"
    write(_code("1"), out)
    assert stat.S_IMODE(os.stat(out).st_mode) == 0o777 & ~mask
    assert stat.S_IMODE(os.stat(out / "demo.c").st_mode) == 0o666 & ~mask
    assert [p.name for p in out.parent.iterdir()] == ["demo"]        # no temporary folder left


def test_an_update_keeps_user_files_and_replaces_only_what_changed(tmp_path):
    out = tmp_path / "demo"
    write(_code("1"), out)
    (out / "demo.o").write_text("user build product")
    code2 = dataclasses.replace(_code("2"), files={**_code("2").files, "Makefile": "# 1\n"})
    written = write(code2, out)
    assert sorted(p.name for p in written) == ["demo.c", "demo.h", "demo.json"]
    assert (out / "demo.o").read_text() == "user build product"
    assert all((out / name).read_text() == text for name, text in code2.files.items())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]


def test_a_failed_update_changes_nothing(tmp_path, monkeypatch):
    """The third replacement fails: the two already replaced are restored."""
    out = tmp_path / "demo"
    write(_code("1"), out)
    before = {p.name: p.read_text() for p in out.iterdir()}
    real_replace = os.replace
    calls = []

    def failing_replace(src, dst):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real_replace(src, dst)

    monkeypatch.setattr(emit_module.os, "replace", failing_replace)
    with pytest.raises(FogenError, match="No space left on device"):
        write(_code("2"), out)
    monkeypatch.setattr(emit_module.os, "replace", real_replace)
    assert {p.name: p.read_text() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]


def test_the_header_with_the_build_stamp_is_written_last(tmp_path, monkeypatch):
    out = tmp_path / "demo"
    write(_code("1"), out)
    order = []
    real_replace = os.replace
    monkeypatch.setattr(emit_module.os, "replace", lambda s, d: (order.append(Path(d).name), real_replace(s, d)))
    write(_code("2"), out)
    assert order[-1] == HEADER and len(order) == 4


def _diverging_result(stopped: bool) -> SimulationResult:
    t = np.linspace(0, 5, 501)
    x1 = np.sin(t)
    x1[-3:] = [40.0, 1e6, -4e20]                       # a finite-time blow-up at the end
    x2 = np.cos(t)
    cols = ["t", "x1", "x2", "u", "r", "dr", "d", "z1", "z2", "alpha1", "D"]
    data = np.column_stack([t, x1, x2, 0 * t, 0 * t, 0 * t, 0 * t, x1, x2, 0 * t, 0 * t])
    return SimulationResult("demo", cols, data, 2, ["D"], stopped="x1 beyond 1e+08 at t = 5 (diverged)"
                            if stopped else None)


def test_divergence_plots_show_the_sane_range_and_mark_it(tmp_path):
    from fogen.simulation.figures import figures

    result = _diverging_result(True)
    paths = plot(result, tmp_path)
    assert len(paths) == 4 and all(p.exists() for p in paths)
    states = figures(result)["states"].axes[0]
    low, high = states.get_ylim()
    assert -4 < low < -1 and 40 < high < 100             # sin/cos and the 40 sample, not 1e6 or 4e20
    marks = [line for line in states.get_lines() if line.get_label().startswith("diverges")]
    assert len(marks) == 1 and marks[0].get_xdata()[0] == pytest.approx(5 - 0.01)


def test_a_run_that_did_not_stop_keeps_matplotlib_limits():
    from fogen.simulation.figures import figures

    states = figures(_diverging_result(False))["states"].axes[0]
    assert states.get_ylim()[0] < -1e20
    assert not [line for line in states.get_lines() if line.get_label().startswith("diverges")]

"""The warnings of a finished run (fogen/simulation/diagnostics.py; docs/method.md#run-warnings):
each kind from a small run that has it, none on the preset as it ships, and the exit codes
they leave alone (0 with warnings; 3 diverged)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from support.helpers import EXAMPLES
import fogen
from fogen.frontend.spec import load_spec, with_overrides
from fogen.simulation.diagnostics import CHATTER_FRACTION

SAMPLED = EXAMPLES / "paper_second_order_sampled.yaml"


def kinds(result) -> list[str]:
    return [w.kind for w in result.warnings]


def test_the_preset_as_it_ships_has_no_warning():
    res = fogen.simulate(SAMPLED)
    assert res.status == "ok" and res.warnings == [] and "WARNINGS" not in res.summary()


def test_readme_first_example_warns_of_chattering(tmp_path, capsys):
    """`fogen simulate examples/paper_second_order.yaml` chatters at +-40 from t ~ 3.5 s: the summary
    line, stderr, --json and the sidecar say so; the exit status stays 0."""
    from fogen.cli import main

    out = tmp_path / "out"
    assert main(["simulate", str(EXAMPLES / "paper_second_order.yaml"), "-o", str(out), "--no-plots", "-q"]) == 0
    captured = capsys.readouterr()
    assert "-- WARNINGS: u chatters: TV(u)/s = " in captured.out
    assert "fogen: warning: u chatters" in captured.err
    assert main(["simulate", str(EXAMPLES / "paper_second_order.yaml"), "-o", str(out), "--no-plots", "-q",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    (chatter,) = summary["run_warnings"]
    assert chatter["kind"] == "chattering" and chatter["value"] > 10 * chatter["threshold"] > 0
    assert summary["status"] == "ok" and summary["exit_code"] == 0
    side = json.loads((out / "paper_second_order.csv.json").read_text())
    assert side["warnings"] == summary["run_warnings"]


def test_chattering_threshold_is_the_range_per_sample():
    """The threshold is CHATTER_FRACTION x the last quarter's range of u per sample, as reported."""
    res = fogen.simulate(EXAMPLES / "paper_second_order.yaml", t_end=10)
    (w,) = res.warnings
    t, u = res.t, res.u
    lq = t >= 7.5
    assert w.threshold == pytest.approx(CHATTER_FRACTION * np.ptp(u[lq]) / 0.01)
    assert w.value == pytest.approx(np.sum(np.abs(np.diff(u[lq]))) / (t[lq][-1] - t[lq][0]))


@pytest.mark.parametrize("kind, overrides, t_end, expect", [
    ("estimate_bound", {"design.D_max": 1}, 4, "D_hat at its bound D_max = 1 for"),
    ("out_of_region", {"region.x": [[-1.2, 1.2], [-0.45, 0.45]]}, 4, "samples outside the operating region"),
    ("saturated", {"actuator.u_max": 2}, 4, "|u| at u_max = 2 for"),
])
def test_each_warning_from_a_small_run(kind, overrides, t_end, expect):
    res = fogen.simulate(with_overrides(load_spec(SAMPLED), overrides), t_end=t_end)
    assert res.status == "ok" and kind in kinds(res)
    w = next(w for w in res.warnings if w.kind == kind)
    assert expect in w.message and w.first_t is not None and 0 <= w.first_t < t_end
    if kind == "saturated":
        assert w.value == pytest.approx(np.mean(np.abs(res.u[:-1]) >= 2 * (1 - 1e-9)))
    if kind == "out_of_region":
        assert w.value == np.count_nonzero(res.raw.status == res.build.manifest.status["OUT_OF_REGION"])
        (note,) = [n for n in res.notes if "OUT_OF_REGION" in n]      # the status's meaning, from the manifest's table
        assert "estimates are frozen for this sample" in note and "unknown status" not in note


def test_divergence_warns_and_exits_3(tmp_path, capsys):
    from fogen.cli import main

    spec = tmp_path / "far.yaml"
    spec.write_text((EXAMPLES / "paper_second_order.yaml").read_text().replace("x0: [0.5, -0.5]", "x0: [3, 0]", 1))
    assert main(["simulate", str(spec), "-o", str(tmp_path / "out"), "--t-end", "1", "--no-plots", "-q",
                 "--json"]) == 3
    summary = json.loads(capsys.readouterr().out)
    assert [w["kind"] for w in summary["run_warnings"]] == ["diverged"] and summary["status"] == "diverged"
    assert "beyond 1e+08 at t = 0.033" in summary["run_warnings"][0]["message"]

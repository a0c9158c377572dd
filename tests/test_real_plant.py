"""The real-plant section of the study (fogen/study/real_plant.py) in its quick variant
(2 s horizons, no 1e4 s runs), through the emitted C: the page and real_plant.json have
every run of the noise x actuator x saturation matrix, their numbers are the CSVs'
numbers, the saturated runs keep abs u <= u_max with u_max = 50 % of the unsaturated
peak, and the goal verdicts follow from the rows. Structure and consistency only: the
values of a 2 s run mean nothing."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from fogen.simulation import metrics as M
from fogen.simulation.outputs import sidecar_path
from fogen.study.readme import section_real_plant
from fogen.study.real_plant import (
    LONG_T, MET, MISSED, NOISE_1E2_TV, NOISE_1E3_TV, NOISE_1E3_Z1, NOISE_STDS, PLANTS, REAL_PLANT_H,
    REAL_PLANT_RUNS, RUN_COLUMNS, SATURATIONS, analyse_real_plant, base_id, long_id, row_cells, run_real_plant,
)
from fogen.study.runs import QUICK_T_END, U_MAX_FRACTION, run_spec
from fogen.study.tables import Table
from support.helpers import ROOT, csv_opens


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    return run_real_plant(tmp_path_factory.mktemp("real_plant"), quick=True, progress=False)


def page_tables(text: str) -> dict[str, list[list[str]]]:
    out, heading = {}, ""
    for line in text.splitlines():
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
        elif line.startswith("| ") and not line.startswith("| ---"):
            out.setdefault(heading, []).append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])])
    return out


def test_the_matrix_of_runs():
    full = {r.id: r for r in REAL_PLANT_RUNS}
    assert len(full) == len(REAL_PLANT_RUNS)
    for key, (_, _, t_end, _) in PLANTS.items():
        cells = {(r.noise or 0.0, r.saturation) for r in REAL_PLANT_RUNS if r.variant == key and not r.full_only}
        assert cells == {(s, sat) for s in NOISE_STDS for sat in ("", *SATURATIONS)}
        for r in REAL_PLANT_RUNS:
            if r.variant == key:
                assert (r.h, r.mode) == (REAL_PLANT_H, "sampled")
                assert r.t_end == (LONG_T if r.full_only else t_end)
                assert r.u_max_of == (base_id(key, 0.0) if r.saturation else "")
        assert {full[long_id(key, s)].saturation for s in SATURATIONS} == set(SATURATIONS)
        assert all(full[long_id(key, s)].full_only and not full[long_id(key, s)].noise for s in SATURATIONS)
    assert PLANTS["ex1"][2] == 200.0 and PLANTS["chua"][2] == 40.0
    # the preset on both plants; the saturated runs need their u_max first
    unsaturated = [r for r in REAL_PLANT_RUNS if not r.u_max_of]
    assert all(run_spec(r).design.preset == "sampled" for r in unsaturated)
    with pytest.raises(ValueError, match="resolve_actuator"):
        run_spec(next(r for r in REAL_PLANT_RUNS if r.u_max_of))


def test_quick_page_has_every_run_and_the_goals(plant):
    assert plant.ok, plant.problems
    text = plant.page.read_text()
    assert text.startswith("# Real plant: measurement noise and actuator limits")
    assert "**Quick mode**" in text and "## Goals" in text and "## Runs" in text
    data = json.loads((plant.out_dir / "real_plant.json").read_text())
    assert data["quick"] is True and data["rows"] == json.loads(json.dumps(plant.rows))
    assert [r["id"] for r in plant.rows] == [r.id for r in REAL_PLANT_RUNS if not r.full_only]
    tables = page_tables(text)
    head, *rows = tables["Runs"]
    assert head == list(RUN_COLUMNS)
    assert rows == [row_cells(r) for r in data["rows"]]
    head, *goals = tables["Goals"]
    assert head == ["goal", "runs", "measured", "verdict"]
    assert [g[3] for g in goals] == [f"**{g['verdict']}**" for g in data["goals"]]
    for g in data["goals"]:
        if str(LONG_T) in "".join(g["runs"]) or "1e4" in g["goal"]:
            assert g["verdict"].startswith("not measured (--quick")
        elif "no goal: reported" in g["goal"]:
            assert g["verdict"] == "reported"
        else:
            assert g["verdict"] in (MET, MISSED)
    # the README's section lists the same goal lines
    lines = section_real_plant(SimpleNamespace(out_dir=plant.out_dir))
    assert "[real_plant.md](real_plant.md)" in "\n".join(lines)
    for g in data["goals"]:
        assert f"- **{g['verdict']}**: {g['goal']}: {g['measured']}" in lines


def test_rows_are_the_csv_numbers(plant):
    csv_dir = plant.out_dir / "runs"
    peaks = {key: M.max_abs(Table.load(csv_dir / f"{base_id(key, 0.0)}.csv").col("u")) for key in PLANTS}
    for r in plant.rows:
        tab = Table.load(csv_dir / f"{r['id']}.csv")
        side = json.loads(sidecar_path(csv_dir / f"{r['id']}.csv").read_text())
        t, u = tab.t, tab.col("u")
        lq = M.last_quarter(t)
        assert t[-1] == pytest.approx(QUICK_T_END) and r["t_end"] == QUICK_T_END
        assert r["u_tv_lq"] == M.total_variation_rate(t[lq], u[lq])
        assert r["z1_lq"] == M.max_abs(tab.col("z1"), lq) and r["u_sup"] == M.max_abs(u)
        assert r["est_sup"] == [[name, M.max_abs(tab.col(name))] for name in tab.est_names]
        assert ("chi" in dict(r["est_sup"])) == (r["saturation"] == "auxiliary")
        assert r["warnings"] == [w["kind"] for w in side["warnings"]]
        assert (side["noise"] or {"std": [0.0]})["std"][0] == r["noise"]
        assert r["diverged_at"] is None and r["bounded"]
        if r["saturation"]:
            # u_max: the fraction of the plant's noise-free unsaturated peak, the same at every noise level
            assert r["u_max"] == float(f"{U_MAX_FRACTION * peaks[r['plant']]:.4g}")
            assert np.all(np.abs(u) <= r["u_max"] * (1 + 1e-12))
            at = np.abs(u) >= r["u_max"] * (1 - 1e-9)
            assert at.any() and "saturated" in r["warnings"]
            assert r["saturated"] == pytest.approx(np.sum(np.diff(t)[at[:-1]]) / (t[-1] - t[0]), rel=1e-9)
        else:
            assert r["u_max"] is None and r["saturated"] is None and "saturated" not in r["warnings"]


def test_goal_verdicts_follow_the_rows(plant):
    by_id = {r["id"]: r for r in plant.rows}
    goals = {g["runs"][0]: g for g in plant.goals}
    r = by_id[base_id("ex1", 1e-3)]
    ok = r["u_tv_lq"] <= NOISE_1E3_TV and r["z1_lq"] <= NOISE_1E3_Z1
    assert goals[r["id"]]["verdict"] == (MET if ok else MISSED)
    r = by_id[base_id("ex1", 1e-2)]
    assert goals[r["id"]]["verdict"] == (MET if r["u_tv_lq"] <= NOISE_1E2_TV and r["bounded"] else MISSED)
    assert base_id("chua", 0.0) in goals


def test_paper_options_are_one_study_at_a_time(tmp_path):
    r = subprocess.run([sys.executable, "-m", "fogen", "paper", "--deployable", "--real-plant", "-o", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT, stdin=subprocess.DEVNULL)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--real-plant" in r.stderr


def test_committed_real_plant_page_agrees_with_its_json():
    """docs/paper/real_plant.md, as committed, prints the rows and goals of docs/paper/real_plant.json."""
    page, data_path = ROOT / "docs" / "paper" / "real_plant.md", ROOT / "docs" / "paper" / "real_plant.json"
    if not (page.exists() and data_path.exists()):
        pytest.skip("docs/paper/real_plant.md not generated")
    data = json.loads(data_path.read_text())
    tables = page_tables(page.read_text())
    assert tables["Runs"][1:] == [row_cells(r) for r in data["rows"]]
    assert [g[:3] + [g[3].strip("*")] for g in tables["Goals"][1:]] == [
        [g["goal"], ", ".join(g["runs"]), g["measured"], g["verdict"]] for g in data["goals"]]
    assert {r["id"] for r in data["rows"]} == {r.id for r in REAL_PLANT_RUNS} or data["quick"]


def test_the_analysis_reads_every_csv_once(plant):
    """analyse_real_plant from the files: each CSV opened once (the saturated runs' u_max
    from their reference's table as loaded, fogen.study.loaded for the metrics), the same rows."""
    with csv_opens(plant.out_dir) as opens:
        again = analyse_real_plant(plant.out_dir, plant.runs, quick=True)
    assert dict(opens) == {f"{r.id}.csv": 1 for r in plant.runs}
    assert again.ok and [{**r, "wall_time": None} for r in again.rows] == [{**r, "wall_time": None} for r in plant.rows]

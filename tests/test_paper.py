"""The paper's study (fogen/study/) on synthetic CSV files: metrics against
independent loops, verdicts against the thresholds, the rho analysis and its
resolution rule, figures (valid PNG, source CSV and sha256 in the metadata), and
the generated README checked against metrics.json, the figures on disk and the
verdict functions. The L1 scheme itself is tested in test_fractional_l1.py."""

from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fogen.simulation.metrics as generic
from fogen.fractional.l1 import caputo_l1
from fogen.study import analyse, run_study
from fogen.study import metrics as study_metrics
from fogen.study import paper
from fogen.study.figures import FIGURES, draw_figure, parse_source, png_text
from fogen.study.metrics import RIPPLE_WINDOW, chaos_check, chaos_metrics, ripple, run_metrics, total_variation_rate
from fogen.study.readme import METRIC_COLUMNS
from fogen.study.rho import RhoWindow, rho_analysis, theta_values
from fogen.fractional.stability import onset_time
from fogen.study.metrics import chattering_onset, deployable_rows
from fogen.study.runs import (
    DEPLOYABLE_RUNS, EPS_MIN_MORE, EX1, MODES, OUTSIDE_THEOREM_1, QUICK_T_END, REFINE_H, RUNS, SOLVERS, VARIANTS,
    Run, RunOutcome, prepare, preset_layer, run_by_id, run_spec,
)
from fogen.study.tables import Table, sha256_file
from fogen.study.thresholds import (
    BAND_MAX, GOAL_TV, GOAL_Z1, RHO_RESOLVED, SMOOTH_TV, THRESHOLDS, UNSTABLE_GROWTH, ZERO_TOL,
)
from fogen.study.verdicts import (
    BOTH, FAILS, HOLDS, NOT_CONTINUOUS, NOT_MEASURED, NOT_SURVIVING, SOME, claims_table, goal_rows,
)
from support.helpers import ROOT, csv_opens, graded_time_grid

EST = {2: ["theta_v1_1", "theta_v2_1", "theta_v2_2", "rho1", "D"],
       3: ["theta_v1_1", "theta_v2_1", "theta_v2_2", "theta_v3_1", "theta_v3_2", "theta_v3_3", "rho1", "rho2", "D"]}
T_SYN = 8.0          # synthetic horizon
H_SYN = 0.01


# --- synthetic runs ---------------------------------------------------------------------

def time_grid(T=T_SYN, h=H_SYN, graded=True):
    """Like the fixed-memory integrator: 16 graded start-up substeps in [0, 4h], then p h."""
    return graded_time_grid(T, h, graded)


def columns(n):
    return (["t"] + [f"x{i}" for i in range(1, n + 1)] + ["u", "r", "dr", "d"] + [f"z{i}" for i in range(1, n + 1)]
            + [f"alpha{i}" for i in range(1, n)] + EST[n])


def write_run(path: Path, n: int, t=None, **series) -> Path:
    """A CSV in the simulator's format; every column not given is 0 (callables get t)."""
    t = time_grid() if t is None else t
    cols = columns(n)
    data = np.zeros((t.size, len(cols)))
    data[:, 0] = t
    for name, value in series.items():
        data[:, cols.index(name)] = value(t) if callable(value) else value
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for row in data:
            w.writerow([repr(float(v)) for v in row])
    return path


def decay(t):
    return 0.5 * np.exp(-3 * t)


def smooth_u(t):
    return 2 * np.sin(t) + 1


def chatter_u(t):
    return smooth_u(t) + 3 * (-1.0) ** np.arange(t.size)


def onset_u(t):
    """Smooth until ONSET_T, then alternating by 3 at every step."""
    return smooth_u(t) + np.where(t >= ONSET_T, 3 * (-1.0) ** np.arange(t.size), 0.0)


ONSET_T = 5.0


def band(t):
    return 0.01 + 0.005 * np.sin(t)


def stays(t):
    return 0.5 + 0 * t


def scenario(out: Path, kind: str) -> Path:
    """Synthetic runs for every run id of the study. kind 'paper': each claim should
    hold; 'refute': none should; 'mixed': 2, 3, 4 only for some settings."""
    runs = out / "runs"
    good = kind == "paper"
    # (1) uncontrolled Example 1
    grow = (lambda t: 0.5 * np.exp(2 * t)) if good else decay
    write_run(runs / "ex1_uncontrolled.csv", 2, x1=grow, x2=grow)
    # (2) z -> 0 (mixed: stabilisation yes, tracking no)
    z_stab = decay if kind in ("paper", "mixed") else stays
    z_track = decay if good else stays
    write_run(runs / "ex1_stab.csv", 2, x1=z_stab, z1=z_stab, z2=z_stab, u=smooth_u if good else chatter_u,
              alpha1=lambda t: np.sin(t), D=lambda t: 1 - np.exp(-t), rho1=lambda t: 0.1 * t)
    # its alpha1 alternates at the step scale: rho_1 is not resolved there (the stabilisation run's is)
    write_run(runs / "ex1_track_sg.csv", 2, x1=np.sin, z1=z_track, z2=z_track, u=smooth_u if good else chatter_u,
              r=np.sin, alpha1=lambda t: np.cos(t) + 0.3 * (-1.0) ** np.arange(t.size), rho1=lambda t: -0.1 * t)
    write_run(runs / "ex1_track_sg_epsmin.csv", 2, z1=band, z2=band, u=smooth_u)
    for run in RUNS:
        if run.group in ("remedy", "refine") and run.id != "ex1_track_sg_epsmin":
            write_run(runs / f"{run.id}.csv", 2, z1=band, z2=band, u=smooth_u)
    # (3) sweep sg: mixed -> a = 0.1 smooth, others chatter
    for run in RUNS:
        if run.group == "sweep" and run.robust == "sg":
            smooth = good or (kind == "mixed" and run.a == 0.1)
            write_run(runs / f"{run.id}.csv", 2, z1=decay, z2=decay, u=smooth_u if smooth else chatter_u)
    # (4) sign: chatters and z1 off 0 (mixed: only at h = 0.01)
    for run_id, h in (("ex1_track_sign", 0.01), ("sweep_sign_h0p01", 0.01), ("sweep_sign_h0p005", 0.005)):
        ok = good or (kind == "mixed" and h == 0.01)
        write_run(runs / f"{run_id}.csv", 2, z1=band if ok else decay, z2=band, u=chatter_u if ok else smooth_u)
    # (5) arctan: smooth, z1 in the band
    write_run(runs / "ex1_track_atan10.csv", 2, z1=band if good else decay, z2=band,
              u=smooth_u if good else chatter_u)
    # (6) chaos: bounded, separating from 1e-8
    write_run(runs / "chua_uncontrolled.csv", 3, x1=np.sin, x2=np.cos, x3=lambda t: np.sin(2 * t))
    sep = (lambda t: np.minimum(1e-8 * np.exp(3 * t), 1.0)) if good else (lambda t: 1e-8 + 0 * t)
    write_run(runs / "chua_uncontrolled_perturbed.csv", 3, x1=lambda t: np.sin(t) + sep(t), x2=np.cos,
              x3=lambda t: np.sin(2 * t))
    # (7) Chua controlled -> origin
    zc = decay if good else stays
    write_run(runs / "chua_controlled.csv", 3, x1=zc, x2=zc, x3=zc, z1=zc, z2=zc, z3=zc, u=smooth_u,
              alpha1=lambda t: np.exp(-t), alpha2=lambda t: np.exp(-2 * t))
    # continuous time (implicit reference): as the discretised runs
    for run_id in ("ex1_stab_implicit", "ex1_track_sg_implicit", "ex1_track_sg_implicit_trapezoid"):
        write_run(runs / f"{run_id}.csv", 2, x1=z_track, z1=z_track, z2=z_track, u=smooth_u)
    for run_id in ("chua_controlled_100", "chua_controlled_implicit"):
        write_run(runs / f"{run_id}.csv", 3, x1=zc, x2=zc, x3=zc, z1=zc, z2=zc, z3=zc, u=smooth_u)
    # the paper's design sampled: smooth, then chattering from t = 5 with a growing D_hat
    for run in RUNS:
        if run.group == "sampled":
            write_run(runs / f"{run.id}.csv", 2, z1=band, z2=band, u=onset_u, D=lambda t: 1 + t)
        elif run.group in ("deployable", "goal"):
            n = 3 if run.example == "chua_hartley.yaml" else 2
            write_run(runs / f"{run.id}.csv", n, z1=band, z2=band, u=smooth_u if good else chatter_u,
                      D=lambda t: 5 * (1 - np.exp(-t)))
    return runs


def metrics_of(runs_dir: Path) -> dict:
    """run_metrics of every CSV plus the chaos entries, as analyse() builds them."""
    metrics = {p.stem: run_metrics(Table.load(p)) for p in sorted(runs_dir.glob("*.csv"))}
    a, b = Table.load(runs_dir / "chua_uncontrolled.csv"), Table.load(runs_dir / "chua_uncontrolled_perturbed.csv")
    metrics["chua_uncontrolled"].update(chaos_metrics(chaos_check(a.t, a.X, b.t, b.X)))
    return metrics


# --- total variation -----------------------------------------------------------------

@pytest.mark.parametrize("A, w, periods, per_period", [(1.0, 1.0, 3, 400), (2.5, 0.5, 2, 64), (0.3, 7.0, 5, 8)])
def test_total_variation_of_a_sine_over_whole_periods(A, w, periods, per_period):
    # samples hit every extremum (per_period divisible by 4), so the discrete TV is exact:
    # 4A per period, periods * 2 pi / w seconds
    k = np.arange(periods * per_period + 1)
    t = k * (2 * np.pi / w) / per_period
    u = A * np.sin(w * t)
    assert total_variation_rate(t, u) == pytest.approx(2 * A * w / np.pi, rel=1e-12)


def test_total_variation_of_a_square_wave_and_a_constant():
    t = np.linspace(0, 10, 1001)
    A = 1.5
    u = A * (-1.0) ** (np.arange(t.size) // 50)      # a jump of 2A every 0.5 s: at t = 0.5, 1, ..., 10
    jumps = int(np.sum(np.diff(u) != 0))
    assert jumps == 20
    assert total_variation_rate(t, u) == pytest.approx(2 * A * jumps / 10, rel=1e-12)
    assert total_variation_rate(t, np.full_like(t, 3.7)) == 0.0
    assert math.isnan(total_variation_rate(t[:1], u[:1]))


# --- metrics against independent loops ------------------------------------------------

def _loop_metrics(path: Path) -> dict:
    """The metrics from the CSV by straightforward loops (independent of fogen.study)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    head, body = rows[0], [[float(v) for v in r] for r in rows[1:]]
    col = {name: [r[k] for r in body] for k, name in enumerate(head)}
    t = col["t"]
    n = len([c for c in head if re.fullmatch(r"x\d+", c)])
    t_cut = t[0] + 0.75 * (t[-1] - t[0])
    lq = [k for k in range(len(t)) if t[k] >= t_cut]
    out = {}
    for i in range(1, n + 1):
        out[f"z{i}_lq"] = max(abs(col[f"z{i}"][k]) for k in lq)
    norm = [math.sqrt(sum(col[f"x{i}"][k] ** 2 for i in range(1, n + 1))) for k in range(len(t))]
    out["x_lq"] = max(norm[k] for k in lq)
    out["x_final"] = norm[-1]
    out["u_sup"] = max(abs(v) for v in col["u"])
    tv = 0.0
    for a, b in zip(lq[:-1], lq[1:]):
        tv += abs(col["u"][b] - col["u"][a])
    out["u_tv_lq"] = tv / (t[lq[-1]] - t[lq[0]])
    half = max(int(round(0.5 * RIPPLE_WINDOW / (t[-1] - t[-2]))), 1)
    for key, name in (("u_ripple_lq", "u"), ("zn_ripple_lq", f"z{n}")):
        y = [col[name][k] for k in lq]
        out[key] = max(abs(y[k] - sum(y[k - half:k + half + 1]) / (2 * half + 1))
                       for k in range(half, len(y) - half))
    first = head.index(f"alpha{n - 1}") + 1
    for name in head[first:]:
        out[f"est_sup_{name}"] = max(abs(v) for v in col[name])
    out["D_final"] = col["D"][-1]
    out["growth"] = max(norm) / norm[0]
    return out


@pytest.mark.parametrize("n", [2, 3])
def test_every_metric_matches_an_independent_loop(tmp_path, n):
    rng = np.random.default_rng(n)
    t = time_grid(5.0)
    series = {c: rng.normal(size=t.size).cumsum() * 0.1 for c in columns(n)[1:]}
    series["x1"] = 0.3 + 0.1 * np.sin(t) + np.exp(t)      # nonzero x(0), growing
    path = write_run(tmp_path / "r.csv", n, t, **series)
    got = run_metrics(Table.load(path))
    want = _loop_metrics(path)
    for key, value in want.items():
        assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
    assert got["est_sup"] == pytest.approx(max(v for k, v in want.items() if k.startswith("est_sup_")))
    # the first time |x| passed UNSTABLE_GROWTH |x(0)|
    norm = np.sqrt(sum(series[f"x{i}"] ** 2 for i in range(1, n + 1)))
    hit = [tk for tk, v in zip(t, norm) if v >= UNSTABLE_GROWTH * norm[0]]
    assert got["t_div"] == (hit[0] if hit else None)


def test_ripple_known_answers():
    t = np.arange(0, 10.0 + 1e-9, 0.01)
    alternating = np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)
    # slow sine plus an alternating +-A: the ripple is A (1 - (-1)^half / w), w = 2 half + 1
    # (the window holds half or half + 1 samples of the centre's sign), up to the sine's curvature
    half = round(0.5 * RIPPLE_WINDOW / 0.01)
    w = 2 * half + 1
    got = ripple(t, np.sin(0.5 * t) + 0.3 * alternating)
    assert got == pytest.approx(0.3 * (1 - (-1) ** half / w), rel=1e-3)
    # smooth: only the moving average's curvature term max|y''| h^2 (w^2 - 1) / 24
    assert ripple(t, np.sin(0.5 * t)) == pytest.approx(0.25 * 0.01**2 * (w * w - 1) / 24, rel=1e-3)
    # halving the step keeps the ripple of the same chattering amplitude (TV per second doubles)
    t2 = np.arange(0, 10.0 + 1e-9, 0.005)
    alt2 = np.where(np.arange(t2.size) % 2 == 0, 1.0, -1.0)
    half2 = round(0.5 * RIPPLE_WINDOW / 0.005)
    assert ripple(t2, 0.3 * alt2) == pytest.approx(0.3 * (1 - (-1) ** half2 / (2 * half2 + 1)), rel=1e-12)
    assert total_variation_rate(t2, 0.3 * alt2) == pytest.approx(2 * total_variation_rate(t, 0.3 * alternating),
                                                                rel=0.01)


def test_stopped_early_and_chaos_check():
    t = np.linspace(0, 10, 1001)
    tab = Table(Path("x.csv"), "0", columns(2), np.zeros((t.size, len(columns(2)))))
    tab.data[:, 0] = t
    tab.data[:, 1] = 1.0
    assert run_metrics(tab, planned_t_end=10.0)["stopped_early"] == 0.0
    assert run_metrics(tab, planned_t_end=40.0)["stopped_early"] == 1.0
    X = np.column_stack([np.sin(t), np.cos(t), 0 * t])
    Y = X.copy()
    Y[:, 0] += 1e-8 * np.exp(2 * t)
    c = chaos_check(t, X, t, Y)
    assert c.max_separation == pytest.approx(1e-8 * np.exp(20))
    assert c.t_max_separation == 10.0 and c.bounded and c.chaotic
    # the perturbed run on other nodes: interpolated
    t2 = np.linspace(0, 10, 501)
    c2 = chaos_check(t, X, t2, np.column_stack([np.interp(t2, t, Y[:, j]) for j in range(3)]))
    assert c2.max_separation == pytest.approx(c.max_separation, rel=1e-2)
    assert not chaos_check(t, X, t, X + 1e-8).chaotic
    assert not chaos_check(t, X * 1e4, t, X * 1e4 + 1).bounded


# --- claims and verdicts ---------------------------------------------------------------

def test_claims_all_hold_on_paper_like_runs(tmp_path):
    rows = claims_table(metrics_of(scenario(tmp_path, "paper")))
    assert [r.number for r in rows] == [1, 2, 3, 4, 5, 6, 7]
    assert {r.number: r.verdict for r in rows} == {k: HOLDS for k in range(1, 8)}, [r.value for r in rows]


def test_claims_none_hold_on_refuting_runs(tmp_path):
    rows = claims_table(metrics_of(scenario(tmp_path, "refute")))
    assert {r.number: r.verdict for r in rows} == {k: FAILS for k in range(1, 8)}, [r.value for r in rows]


def test_claims_hold_only_for_some_settings(tmp_path):
    rows = {r.number: r for r in claims_table(metrics_of(scenario(tmp_path, "mixed")))}
    assert rows[2].verdict == SOME and "stabilisation" in rows[2].value
    assert rows[3].verdict == SOME and "a = 0.1, h = 0.01" in rows[3].value
    assert rows[4].verdict == SOME and "h = 0.005" in rows[4].value


def test_verdicts_follow_the_thresholds_at_their_edges():
    def base():
        return {"ex1_track_atan10": {"u_tv_lq": SMOOTH_TV, "z1_lq": BAND_MAX, "z2_lq": 0.0}}

    assert claims_table(base())[4].verdict == HOLDS                       # both at the edge: inclusive
    m = base()
    m["ex1_track_atan10"]["u_tv_lq"] = SMOOTH_TV * (1 + 1e-9)
    assert claims_table(m)[4].verdict == FAILS                            # chatters
    m = base()
    m["ex1_track_atan10"]["z1_lq"] = ZERO_TOL
    assert claims_table(m)[4].verdict == FAILS                            # reached 0: no band
    assert claims_table({})[0].verdict == NOT_MEASURED
    z = {"z1_lq": ZERO_TOL, "z2_lq": ZERO_TOL}
    assert claims_table({"ex1_stab": z, "ex1_track_sg": z})[1].verdict == HOLDS
    assert claims_table({"ex1_uncontrolled": {"growth": UNSTABLE_GROWTH, "t_div": 1.0}})[0].verdict == HOLDS
    assert claims_table({"ex1_uncontrolled": {"growth": 99.0, "t_div": None}})[0].verdict == FAILS


# --- one definition of the generic metrics ---------------------------------------------

def test_the_study_uses_the_generic_metric_functions():
    for name in ("last_quarter", "max_abs", "total_variation_rate", "ripple", "RIPPLE_WINDOW"):
        assert getattr(study_metrics, name) is getattr(generic, name), name
        assert getattr(paper, name) is getattr(generic, name), name


# --- the rho analysis ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def ex1():
    return prepare(run_by_id("ex1_stab"))


def test_chain_rule_of_example_1_matches_the_paper_by_hand(tmp_path, ex1):
    spec, ctrl = ex1
    t = time_grid(2.0)
    rng = np.random.default_rng(5)
    x1, x2, th = (0.5 * np.sin(t + k) + 0.1 * rng.normal(size=t.size) for k in range(3))
    r = 0.3 * np.cos(t)
    z1 = x1 - r          # CR is a function of the base columns (x, r, dr, estimates, u, d): z1 = x1 - r
    alpha1 = np.sin(t) + t
    path = write_run(tmp_path / "ex1_stab.csv", 2, t, x1=x1, x2=x2, r=r, theta_v1_1=th, alpha1=alpha1,
                     rho1=lambda t: 0.2 * t - 0.1)
    (series,) = rho_analysis(ctrl, theta_values(spec.simulation), Table.load(path))
    # alpha_1 = -c1 (x1 - r) - phi1 th + D^a r, phi1 = -0.4 x1^2; D^a x1 = x2 + phi1 theta1 (theta1 = 1);
    # D^a th = Gamma1 z1 phi1 (Gamma1 = 2)
    phi1 = -0.4 * x1 ** 2
    cr = (-30 + 0.8 * x1 * th) * (x2 + phi1) + (-phi1) * 2 * z1 * phi1
    np.testing.assert_allclose(series.chain_rule, cr, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(series.caputo, caputo_l1(t, alpha1, 0.95))
    np.testing.assert_allclose(series.rho[1:], (cr - series.caputo)[1:])
    assert np.isnan(series.rho[0])
    np.testing.assert_allclose(series.rho_hat, 0.2 * t - 0.1)
    s = series.summary()
    assert s["sup_rho_hat"] == pytest.approx(0.3) and s["min_rho_hat"] == pytest.approx(-0.1)
    assert "covered_lq" not in s                       # no |rho| <= rho_hat test: rho_hat is no bound
    # smooth alpha1: the L1 error is far below rho, which is resolved and reported over both windows
    lq = generic.last_quarter(t)
    assert s["resolved"] and s["resolved_lq"]
    assert s["sup_rho"] == pytest.approx(np.max(np.abs(series.rho[16:])))    # from the first uniform node
    assert s["sup_rho_lq"] == pytest.approx(np.max(np.abs(series.rho[lq])))
    assert s["l1_error_ratio_lq"] == pytest.approx(s["l1_error_lq"] / s["sup_rho_lq"])


def test_rho_of_a_chattering_alpha_is_not_resolved(tmp_path, ex1):
    spec, ctrl = ex1
    t = time_grid(2.0)
    alternating = 0.3 * (-1.0) ** np.arange(t.size)
    path = write_run(tmp_path / "ex1_stab.csv", 2, t, x1=0.5 * np.sin(t), x2=0.5 * np.cos(t),
                     alpha1=np.sin(t) + alternating)
    (series,) = rho_analysis(ctrl, theta_values(spec.simulation), Table.load(path))
    s = series.summary()
    assert not s["resolved"] and not s["resolved_lq"]
    assert s["sup_rho"] is None and s["sup_rho_lq"] is None
    assert s["l1_error_ratio_lq"] > RHO_RESOLVED
    # the error estimate is what the rule compares: the same window, measured directly
    w = series.window(generic.last_quarter(t))
    assert w.l1_error == s["l1_error_lq"] and not w.resolved


def test_rho_resolution_rule_at_its_edge():
    assert RhoWindow(2.0, RHO_RESOLVED * 2.0).resolved                   # inclusive
    assert not RhoWindow(2.0, RHO_RESOLVED * 2.0 * (1 + 1e-9)).resolved
    assert not RhoWindow(2.0, math.nan).resolved and not RhoWindow(math.nan, 0.0).resolved
    assert RhoWindow(0.0, 0.0).resolved                                  # rho = 0 exactly, no error
    assert not RhoWindow(0.0, 1e-300).resolved and RhoWindow(0.0, 1e-300).ratio == math.inf


# --- figures and README --------------------------------------------------------------------

@pytest.fixture(scope="module")
def study_opens(tmp_path_factory):
    """The synthetic study (runs planned to T_SYN, as simulate_runs records them) and how
    often analyse() opened each CSV."""
    out = tmp_path_factory.mktemp("paper")
    runs_dir = scenario(out, "paper")
    outcomes = {r.id: RunOutcome(r, runs_dir / f"{r.id}.csv", planned_t_end=T_SYN) for r in RUNS}
    with csv_opens(out) as opens:
        study = analyse(out, RUNS, outcomes=outcomes)
    return study, dict(opens)


@pytest.fixture(scope="module")
def study(study_opens):
    return study_opens[0]


def test_the_study_reads_every_csv_once(study_opens):
    """One LoadedRun per run: metrics, rho, chaos check, the 24 figures and the tables all
    work from the one read of each file (before: 180 opens for 52 files)."""
    study, opens = study_opens
    assert study.ok, study.problems
    assert opens == {f"{r.id}.csv": 1 for r in RUNS}
    assert set(study.loaded) == {r.id for r in RUNS}
    assert all(lr.metrics is study.metrics[run_id] for run_id, lr in study.loaded.items())
    assert {lr.status for lr in study.loaded.values()} == {"complete"}


def _runs_status(study) -> dict[str, str]:
    return {row[0]: row[7] for row in readme_tables(study.readme.read_text())["Runs"][1:]}


def test_analyse_alone_reports_a_run_cut_before_its_horizon_as_stopped(tmp_path):
    """From the files alone (no RunOutcome): the planned horizon is the spec's (QUICK_T_END in
    quick mode); a CSV that ends before it is a stopped run, with the time it stopped."""
    runs = [run_by_id("ex1_uncontrolled"), run_by_id("ex1_stab")]
    runs_dir = tmp_path / "runs"
    write_run(runs_dir / "ex1_uncontrolled.csv", 2, t=time_grid(QUICK_T_END), x1=decay, x2=decay)
    stab = write_run(runs_dir / "ex1_stab.csv", 2, t=time_grid(1.0), x1=decay, z1=decay, z2=decay, u=smooth_u)
    study = analyse(tmp_path, runs, quick=True)
    done, cut = study.loaded["ex1_uncontrolled"], study.loaded["ex1_stab"]
    assert (done.status, done.t_stop, done.planned_t_end) == ("complete", None, QUICK_T_END)
    assert (cut.status, cut.t_stop, cut.planned_t_end) == ("stopped", 1.0, QUICK_T_END)
    assert cut.stopped == study.outcomes["ex1_stab"].stopped == f"ended at t = 1 before its t_end = {QUICK_T_END:g}"
    assert (study.metrics["ex1_uncontrolled"]["stopped_early"], study.metrics["ex1_stab"]["stopped_early"]) == (0, 1)
    stored = json.loads((tmp_path / "metrics.json").read_text())["metrics"]
    assert stored["ex1_stab"]["stopped_early"] == 1.0 and stored["ex1_stab"]["t_last"] == 1.0
    assert _runs_status(study) == {"ex1_uncontrolled": "complete",
                                   "ex1_stab": f"stopped: ended at t = 1 before its t_end = {QUICK_T_END:g}"}
    # not quick: the spec's 40 s, which neither file reaches
    study = analyse(tmp_path, runs)
    assert {k: (lr.status, lr.t_stop) for k, lr in study.loaded.items()} == {
        "ex1_uncontrolled": ("stopped", QUICK_T_END), "ex1_stab": ("stopped", 1.0)}
    # the simulator's reason from the sidecar when it describes this file; a stale one is ignored
    side = Path(f"{stab}.json")
    side.write_text(json.dumps({"rows": time_grid(1.0).size, "t_end": 1.0, "stopped": "x1 beyond 1e+08 at t = 1"}))
    study = analyse(tmp_path, runs, quick=True)
    assert (study.loaded["ex1_stab"].stopped, study.loaded["ex1_stab"].t_stop) == ("x1 beyond 1e+08 at t = 1", 1.0)
    side.write_text(json.dumps({"rows": time_grid(QUICK_T_END).size, "t_end": QUICK_T_END, "stopped": None}))
    assert analyse(tmp_path, runs, quick=True).loaded["ex1_stab"].status == "stopped"


def test_every_figure_is_a_png_naming_its_csv_files(study):
    import matplotlib.image as mpimg

    assert study.ok, study.problems
    assert {f.fig.id for f in study.figures} == {f.id for f in FIGURES}
    assert sum(1 for f in study.figures if f.fig.paper) == 15          # the paper's 15 figure captions
    for f in study.figures:
        raw = f.path.read_bytes()
        assert raw[:8] == b"\x89PNG\r\n\x1a\n"
        assert mpimg.imread(f.path).ndim == 3
        sources = parse_source(png_text(f.path)["Source"])
        assert set(sources) == {f"{r}.csv" for r in f.fig.runs}, f.fig.id
        for name, digest in sources.items():
            assert digest == sha256_file(study.out_dir / "runs" / name)


def test_regenerating_a_figure_after_changing_its_csv_changes_the_hash(study, tmp_path):
    fig_def = next(f for f in FIGURES if f.id == "fig02_yz2_d")
    csv_path = tmp_path / "ex1_stab.csv"
    write_run(csv_path, 2, z1=decay, z2=decay)
    first = draw_figure(fig_def, {"ex1_stab": csv_path}, tmp_path / "f.png")
    before = parse_source(png_text(first.path)["Source"])["ex1_stab.csv"]
    write_run(csv_path, 2, z1=decay, z2=lambda t: 2 * decay(t))
    second = draw_figure(fig_def, {"ex1_stab": csv_path}, tmp_path / "f.png")
    after = parse_source(png_text(second.path)["Source"])["ex1_stab.csv"]
    assert before != after == sha256_file(csv_path)


def test_drawing_a_figure_leaves_matplotlib_global_state_alone(tmp_path):
    """No pyplot, no backend switch: a fresh interpreter draws one figure."""
    csv_path = write_run(tmp_path / "ex1_stab.csv", 2, z1=decay, z2=decay)
    code = (
        "import sys, matplotlib\n"
        "matplotlib.use = lambda *a, **k: sys.exit('matplotlib.use called')\n"
        "from pathlib import Path\n"
        "from fogen.study.figures import FIGURES, draw_figure\n"
        "f = next(f for f in FIGURES if f.id == 'fig02_yz2_d')\n"
        f"draw_figure(f, {{'ex1_stab': Path({str(csv_path)!r})}}, Path({str(tmp_path / 'f.png')!r}))\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "f.png").exists()


# README parsing: sections -> tables, by the Markdown the generator writes (md_row escapes '|')

def _cells(line: str) -> list[str]:
    inner = line.strip()[1:-1]
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", inner)]


def readme_tables(text: str) -> dict[str, list[list[str]]]:
    """Heading -> the rows of the table under it (header first, separator dropped)."""
    out: dict[str, list[list[str]]] = {}
    heading = ""
    for line in text.splitlines():
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
        elif line.startswith("| ") and not line.startswith("| ---"):
            out.setdefault(heading, []).append(_cells(line))
    return out


def _same_number(cell: str, value) -> bool:
    """The cell shows value to 3 significant digits ('-' for None)."""
    if value is None:
        return cell == "-"
    x = float(cell)
    if not math.isfinite(value):
        return str(x) == str(float(value))
    return x == pytest.approx(value, rel=5.1e-3, abs=1e-300)


def check_readme_against_metrics(text: str, data: dict) -> None:
    """The README's numbers are the metrics.json numbers; its claims table is the
    verdict functions applied to those metrics."""
    tables = readme_tables(text)
    metrics = data["metrics"]
    # claims: from the metrics as stored, and as stored
    want = claims_table(metrics, RUNS)
    rows = tables["Claims of section 5"][1:]
    assert [int(r[0]) for r in rows] == [c.number for c in want]
    for row, c, stored in zip(rows, want, data["claims"], strict=True):
        assert row[1:] == [c.claim, c.metric, c.value, f"**{c.verdict}**", c.continuous or "-"], c.number
        assert stored == {"number": c.number, "claim": c.claim, "metric": c.metric, "value": c.value,
                          "verdict": c.verdict, "continuous": c.continuous}
    check_deployable_tables(tables, data)
    # the metrics table
    head, *rows = tables["Metrics of every run"]
    assert head == ["run"] + [h for _, h in METRIC_COLUMNS]
    assert [r[0] for r in rows] == [run.id for run in RUNS if run.id in metrics]
    for row in rows:
        for cell, (key, _) in zip(row[1:], METRIC_COLUMNS, strict=True):
            assert _same_number(cell, metrics[row[0]].get(key)), (row[0], key, cell)
    # the rho table, and the resolution rule behind its cells
    head, *rows = tables["The approximation error rho"]
    summaries = {(run_id, f"rho_{s['index']}"): s for run_id, series in data["rho"].items() for s in series}
    assert sorted((r[0], r[1]) for r in rows) == sorted(summaries)
    for row in rows:
        run_id, s = row[0], summaries[(row[0], row[1])]
        for cell, key in zip(row[2:], ("sup_chain_rule", "sup_caputo", None, "l1_error", None, "l1_error_lq",
                                       "min_rho_hat", "rho_hat_final")):
            if key is not None:
                assert _same_number(cell, s[key]), (run_id, key, cell)
        for cell, sfx in ((row[4], ""), (row[6], "_lq")):
            assert s[f"resolved{sfx}"] == (s[f"l1_error_ratio{sfx}"] <= RHO_RESOLVED)
            if s[f"resolved{sfx}"]:
                assert _same_number(cell, s[f"sup_rho{sfx}"]) and s[f"l1_error{sfx}"] <= RHO_RESOLVED * float(cell) * 1.01
            else:
                m = re.fullmatch(r"not resolved \((\d+)%\)", cell)
                assert m and abs(int(m.group(1)) - 100 * s[f"l1_error_ratio{sfx}"]) <= 0.5, cell
                assert s[f"sup_rho{sfx}"] is None
    # the thresholds: stored, and listed with their values
    assert data["thresholds"] == {k: v for k, (v, _) in THRESHOLDS.items()}
    for name, value in data["thresholds"].items():
        assert f"- `{name}` = {value:g}: " in text, name


def check_deployable_tables(tables: dict, data: dict) -> None:
    """The deployable, goal and sampled tables: recomputed from the stored run metrics,
    and the README cells are those numbers."""
    metrics = data["metrics"]
    runs = RUNS if data.get("kind", "paper") == "paper" else DEPLOYABLE_RUNS
    want = deployable_rows(metrics, runs)
    assert data["deployable"] == json.loads(json.dumps(want))
    rows = tables.get("Deployable variants (Example 1 tracking)", [[]])[1:]
    assert len(rows) == len(want)
    for row, r in zip(rows, want):
        assert row[:4] == [r["variant"], f"{r['h']:g}", r["mode"], f"{r['t_end']:g}"]
        for cell, key in zip(row[4:9], ("u_tv_lq", "z1_lq", "u_sup", "D_final", "D_sup")):
            assert _same_number(cell, r[key]), (r["id"], key, cell)
        assert (row[9] == "-") == (r["diverged_at"] is None)
        # a diverged run is one that stopped early: its t_last
        m = metrics[r["id"]]
        assert (r["diverged_at"] is not None) == bool(m.get("stopped_early"))
    goals = goal_rows(metrics, {g["run"]: g["D_max"] for g in data["goals"]})
    assert data["goals"] == json.loads(json.dumps(goals))
    rows = tables["Goals of the deployable design"][1:]
    if goals:
        assert [r[1] for r in rows] == [g["run"] for g in goals]
        for row, g in zip(rows, goals):
            assert _same_number(row[2], g["u_tv_lq"]) and _same_number(row[3], g["z1_lq"])
            assert row[-1] == ("**yes**" if g["met"] else "**no**")
            if g["kind"] == "short":
                assert g["met"] == (g["u_tv_lq"] <= GOAL_TV and g["z1_lq"] <= GOAL_Z1 and not g["diverged"])
            else:
                assert g["met"] == (not g["diverged"] and g["D_sup"] is not None and g["D_sup"] <= g["D_max"])
    if data.get("kind", "paper") == "paper":
        rows = tables["The paper's design, sampled"][1:]
        assert [r[0] for r in rows] == [r["id"] for r in data["sampled"]]
        for row, r in zip(rows, data["sampled"]):
            for cell, key in zip(row[4:8], ("onset", "D_at_onset", "t_star_D1", "t_star_D_onset")):
                assert _same_number(cell, r[key]), (r["id"], key, cell)
            assert r["t_star_D1"] == pytest.approx(onset_time(r["alpha"], r["h"], 1.0, r["a"], r["k0"]))


def test_readme_numbers_are_the_metrics_json_numbers(study):
    data = json.loads((study.out_dir / "metrics.json").read_text())
    check_readme_against_metrics(study.readme.read_text(), data)
    # both branches of the rho rule are exercised by the synthetic runs
    flags = {s["resolved_lq"] for series in data["rho"].values() for s in series}
    assert flags == {True, False}


@pytest.mark.parametrize("folder", ["paper", "paper/deployable"])
def test_committed_docs_paper_readme_agrees_with_its_metrics_json(folder):
    readme, metrics = ROOT / "docs" / folder / "README.md", ROOT / "docs" / folder / "metrics.json"
    if not (readme.exists() and metrics.exists()):
        pytest.skip(f"docs/{folder} not generated")
    data = json.loads(metrics.read_text())
    if data.get("kind", "paper") == "paper":
        check_readme_against_metrics(readme.read_text(), data)
    else:
        check_deployable_tables(readme_tables(readme.read_text()), data)


def test_every_figure_in_the_readme_exists_and_names_its_csv_sha256(study):
    text = study.readme.read_text()
    images = re.findall(r"!\[([\w\-]+)\]\(([^)]+)\)", text)
    assert {fid for fid, _ in images} == {f.id for f in FIGURES}
    by_id = {f.id: f for f in FIGURES}
    for fid, rel in images:
        png = study.out_dir / rel
        assert png.is_file(), rel
        sources = parse_source(png_text(png)["Source"])
        assert set(sources) == {f"{r}.csv" for r in by_id[fid].runs}, fid
        block = text.split(f"![{fid}]({rel})")[1].split("\n### ")[0]
        for name, digest in sources.items():
            assert digest == sha256_file(study.out_dir / "runs" / name), (fid, name)
            assert f"`{name}` (sha256 {digest[:12]}...)" in block, (fid, name)


def test_readme_sections_and_runs(study):
    text = study.readme.read_text()
    for heading in ("## Claims of section 5", "## Where we differ from the paper", "## Runs",
                    "## Continuous time: the implicit reference", "## The paper's design, sampled",
                    "## Deployable variants (Example 1 tracking)", "## Goals of the deployable design",
                    "## Metrics of every run", "## The approximation error rho", "## Chaos check", "## Figures"):
        assert heading in text
    assert "robust-term variant" in text and "liu" not in text.lower()
    assert OUTSIDE_THEOREM_1 in text
    head, *rows = readme_tables(text)["Runs"]
    assert head[:5] == ["run", "what", "example", "mode", "solver"]
    assert [(r[0], r[3], r[4]) for r in rows] == [(run.id, run.mode, run.solver) for run in RUNS]
    differ = text.split("## Where we differ from the paper")[1].split("\n## ")[0]
    assert "docs/method.md#rho-hat-is-not-a-bound" in differ and "docs/method.md#sign-of-z-in-the-proof" in differ
    assert "abs(rho) <= rho_hat" not in readme_tables(text)["The approximation error rho"][0]


def test_readme_lists_every_claim_not_confirmed(tmp_path):
    study = analyse(tmp_path, RUNS[:2])        # only two runs: most claims not measured
    text = study.readme.read_text()
    differ = text.split("## Where we differ from the paper")[1].split("\n## ")[0]
    for row in study.claims:
        assert (f"Claim {row.number}," in differ) == (row.verdict != HOLDS)
    assert "no CSV" in text                                 # the missing runs are reported


# --- the study as data -------------------------------------------------------------------

def test_the_runs_cover_the_study():
    ids = {r.id for r in RUNS}
    assert {"ex1_uncontrolled", "ex1_stab", "ex1_track_sg", "ex1_track_sign", "ex1_track_atan10",
            "chua_uncontrolled", "chua_controlled"} <= ids
    assert len(ids) == len(RUNS)
    sweep = {(r.a, r.h) for r in RUNS if r.group == "sweep" and r.robust == "sg"}
    assert sweep == {(a, h) for a in (0.1, 0.5, 1.0, 2.0) for h in (0.01, 0.005)}
    remedy = [r for r in RUNS if r.eps_min]
    assert [r.eps_min for r in remedy] == [1e-3, *EPS_MIN_MORE]
    assert all(OUTSIDE_THEOREM_1 in r.label for r in remedy)
    refine = [r for r in RUNS if r.group == "refine"]
    assert [r.h for r in refine] == list(REFINE_H) and all(r.robust == "sg" and not r.eps_min for r in refine)
    assert {(r.mode, r.solver) for r in RUNS} == {("joint", "pece"), ("joint", "implicit"),
                                                  ("joint", "implicit-trapezoid"), ("sampled", "pece")}
    implicit = {r.id: r for r in RUNS if r.solver == "implicit"}
    assert {"ex1_stab_implicit", "ex1_track_sg_implicit", "chua_controlled_implicit"} <= set(implicit)
    assert implicit["chua_controlled_implicit"].t_end == 100.0
    assert {r.h for r in RUNS if r.group == "sampled"} == {0.01, 0.001}
    cells = {(r.variant, r.h, r.mode, r.t_end) for r in RUNS + DEPLOYABLE_RUNS if r.group == "deployable"}
    assert cells == {(v, h, mode, T) for v in VARIANTS for h in (0.01, 0.001) for mode in ("joint", "sampled")
                     for T in (40.0, 600.0)}
    for run in RUNS:
        assert "liu" not in run.label.lower()
        spec = run_spec(run)
        assert spec.design.robust == (run.robust or "sg")
    for f in FIGURES:
        assert "liu" not in f.caption.lower()
        assert set(f.runs) <= ids


def test_run_mode_and_solver_are_checked():
    assert (MODES, SOLVERS) == (("joint", "sampled"), ("pece", "implicit", "implicit-trapezoid"))
    with pytest.raises(ValueError, match="mode 'held'"):
        Run("x", EX1, mode="held")
    with pytest.raises(ValueError, match="solver 'rk4'"):
        Run("x", EX1, solver="rk4")
    with pytest.raises(ValueError, match="mode 'joint'"):
        Run("x", EX1, mode="sampled", solver="implicit")


def test_deployable_variants_are_the_spec_keys():
    """Each variant is its modifications and nothing else; the layer is the one the
    sampled preset derives at that h."""
    from fogen.design.model import build_model

    for run in (r for r in RUNS + DEPLOYABLE_RUNS if r.group == "deployable"):
        m = build_model(run_spec(run))          # the modifications as the rules resolve them
        layer = run.variant != "paper"
        assert (m.eps_min == preset_layer(run.h)) == layer, run.id
        assert (m.D_max is not None) == (run.variant == "layer + cap"), run.id
        assert (m.sigma_theta > 0) == (run.variant == "layer + sigma-leakage"), run.id
        assert m.dead_zone == (run.variant == "layer + dead zone"), run.id
    assert float(preset_layer(0.01)) == pytest.approx(0.467) and preset_layer(0.001) < preset_layer(0.01)


def test_verdict_split_continuous_time_against_discretisation():
    zero = {"z1_lq": 0.0, "z2_lq": 0.0, "z3_lq": 0.0, "x_lq": 0.0, "x_final": 0.0, "t_last": 40.0}
    off = dict(zero, z1_lq=0.5, x_lq=0.5)
    stopped = dict(zero, stopped_early=1.0, t_last=20.0)

    def row(number, disc, cont):
        ids = {2: (("ex1_stab", "ex1_track_sg"), ("ex1_stab_implicit", "ex1_track_sg_implicit")),
               7: (("chua_controlled", "chua_controlled_100"), ("chua_controlled_implicit",))}[number]
        m = {i: disc for i in ids[0]} | {i: cont for i in ids[1]}
        return claims_table(m)[number - 1]

    for number in (2, 7):
        assert (row(number, off, zero).verdict, row(number, off, zero).continuous) == (FAILS, NOT_SURVIVING)
        assert row(number, off, off).continuous == NOT_CONTINUOUS
        assert (row(number, zero, zero).verdict, row(number, zero, zero).continuous) == (HOLDS, BOTH)
        assert row(number, zero, stopped).continuous == NOT_CONTINUOUS          # a run that ended early
        assert "run ended at t = 20" in row(number, zero, stopped).value
    assert claims_table({"ex1_stab": zero, "ex1_track_sg": zero})[1].continuous == "continuous time not measured"
    # claim 3: the discretised loop chatters, the continuous-time one does not
    chat, calm = {"u_tv_lq": 2 * SMOOTH_TV}, {"u_tv_lq": 0.5 * SMOOTH_TV}
    row3 = claims_table({"ex1_stab": chat, "ex1_track_sg": chat, "ex1_stab_implicit": calm,
                         "ex1_track_sg_implicit": calm})[2]
    assert (row3.verdict, row3.continuous) == (FAILS, NOT_SURVIVING)
    # the other claims have no continuous-time runs
    assert all(c.continuous == "" for c in claims_table({}) if c.number not in (2, 3, 7))


def test_chattering_onset_and_the_sampled_rows(study):
    t = time_grid(12.0)
    assert chattering_onset(t, smooth_u(t), H_SYN) is None
    onset = chattering_onset(t, onset_u(t), H_SYN)
    # the run warnings' test on the trailing second: TV(u)/s above 0.05 R/h, R the window's range
    # (about 6 + 4 here), so TV/s must pass 0.05 (6 + 4)/h = 50/s: 6 per step after ONSET_T, i.e.
    # within the first ten steps
    assert ONSET_T <= onset <= ONSET_T + 10 * H_SYN
    # a burst that calms down again is not the onset; chattering that stops before the end is none
    burst = onset_u(t) + np.where((t > 1.5) & (t < 2.5), 2 * (-1.0) ** np.arange(t.size), 0.0)
    assert chattering_onset(t, burst, H_SYN) == onset
    assert chattering_onset(t, np.where(t < 10.0, onset_u(t), smooth_u(t)), H_SYN) is None
    rows = {r["id"]: r for r in study.sampled}
    assert set(rows) == {r.id for r in RUNS if r.group == "sampled"}
    for r in rows.values():
        assert r["onset"] == pytest.approx(chattering_onset(time_grid(), onset_u(time_grid()), r["h"]))
        assert r["D_at_onset"] == pytest.approx(1 + r["onset"], rel=1e-3)
        assert r["t_star_D_onset"] == pytest.approx(onset_time(0.95, r["h"], r["D_at_onset"], 1.0, 31.0))


def test_overrides_are_applied():
    s = run_spec(run_by_id("sweep_sg_a0p1_h0p005"))
    assert (float(s.design.a), float(s.simulation.h), s.design.robust) == (0.1, 0.005, "sg")
    if getattr(s, "integrator", None) is not None:
        assert float(s.integrator.h) == 0.005
        from fogen.design.model import build_model

        assert build_model(s).h == 0.005
    s = run_spec(run_by_id("chua_uncontrolled_perturbed"))
    assert float(s.simulation.x0[0]) == pytest.approx(0.8 + 1e-8, abs=1e-15)
    s = run_spec(Run("x", EX1, r="sin(2*t)", robust="atan10", eps_min=1e-3))
    assert str(s.simulation.r) == "sin(2*t)" and s.design.robust == "atan10" and float(s.design.eps_min) == 1e-3


def test_quick_study_through_the_simulator(tmp_path):
    """End to end through fogen.simulation.simulate and the emitted C driver (the CLI's
    import path, fogen.study.paper.run_study, is the same function)."""
    assert paper.run_study is run_study
    runs = [run_by_id("ex1_stab"), run_by_id("ex1_uncontrolled")]
    study = run_study(tmp_path, quick=True, runs=runs, progress=False)
    errors = [o.error for o in study.outcomes.values() if o.error]
    assert not errors, errors
    assert study.metrics["ex1_stab"]["t_last"] == pytest.approx(QUICK_T_END, abs=0.02)
    assert "Quick mode" in study.readme.read_text()
    assert {k: lr.status for k, lr in study.loaded.items()} == {"ex1_stab": "complete", "ex1_uncontrolled": "complete"}
    # the files alone give the same numbers as the simulation's outcomes
    assert analyse(tmp_path, runs, quick=True).metrics == study.metrics
    # the CSV cut to its first half (its sidecar, written by the simulator, now stale): stopped there
    csv_path = tmp_path / "runs" / "ex1_stab.csv"
    lines = csv_path.read_text().splitlines(keepends=True)
    csv_path.write_text("".join(lines[:len(lines) // 2]))
    t_cut = float(lines[len(lines) // 2 - 1].split(",")[0])
    again = analyse(tmp_path, runs, quick=True)
    assert (again.loaded["ex1_stab"].status, again.loaded["ex1_stab"].t_stop) == ("stopped", t_cut)
    assert again.metrics["ex1_stab"]["stopped_early"] == 1.0 and again.loaded["ex1_uncontrolled"].status == "complete"
    assert _runs_status(again)["ex1_stab"].startswith(f"stopped: ended at t = {t_cut:.6g} before")

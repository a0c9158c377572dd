"""The analysis layer of the paper's study (fogen/paper.py), on synthetic CSV files:
metrics against independent loops, verdicts against the thresholds, the L1 Caputo
derivative against exact derivatives, figures (valid PNG, source CSV and sha256 in
the metadata) and the generated README."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest

from fogen.study import paper
from fogen.study.paper import (
    FAILS, HOLDS, NOT_MEASURED, SOME, Table, caputo_l1, chaos_check, claims_table,
    draw_figure, png_text, parse_source, run_metrics, total_variation_rate,
)

EST = {2: ["theta_v1_1", "theta_v2_1", "theta_v2_2", "rho1", "D"],
       3: ["theta_v1_1", "theta_v2_1", "theta_v2_2", "theta_v3_1", "theta_v3_2", "theta_v3_3", "rho1", "rho2", "D"]}
T_SYN = 8.0          # synthetic horizon
H_SYN = 0.01


# --- synthetic runs ---------------------------------------------------------------------

def time_grid(T=T_SYN, h=H_SYN, graded=True):
    """Like the fixed-memory integrator: 16 graded start-up substeps in [0, 4h], then p h."""
    tail = h * np.arange(4 if graded else 0, int(round(T / h)) + 1)
    if not graded:
        return tail
    return np.concatenate([4 * h * (np.arange(16) / 16) ** 3, tail])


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
    write_run(runs / "ex1_track_sg.csv", 2, x1=np.sin, z1=z_track, z2=z_track, u=smooth_u if good else chatter_u,
              r=np.sin, alpha1=np.cos)
    write_run(runs / "ex1_track_sg_epsmin.csv", 2, z1=band, z2=band, u=smooth_u)
    for run in paper.RUNS:
        if run.group in ("remedy", "refine") and run.id != "ex1_track_sg_epsmin":
            write_run(runs / f"{run.id}.csv", 2, z1=band, z2=band, u=smooth_u)
    # (3) sweep sg: mixed -> a = 0.1 smooth, others chatter
    for run in paper.RUNS:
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
    return runs


def metrics_of(runs_dir: Path) -> dict:
    """run_metrics of every CSV plus the chaos entries, as analyse() builds them."""
    metrics = {p.stem: run_metrics(Table.load(p)) for p in sorted(runs_dir.glob("*.csv"))}
    a, b = Table.load(runs_dir / "chua_uncontrolled.csv"), Table.load(runs_dir / "chua_uncontrolled_perturbed.csv")
    c = chaos_check(a.t, a.X, b.t, b.X)
    metrics["chua_uncontrolled"].update(chaos_max_separation=c.max_separation, chaos_t_max_separation=c.t_max_separation,
                                        chaos_initial_separation=c.initial_separation, chaos_max_norm=c.max_norm,
                                        chaos_bounded=float(c.bounded))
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
    """The metrics from the CSV by straightforward loops (independent of fogen.study.paper)."""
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
    half = max(int(round(0.5 * paper.RIPPLE_WINDOW / (t[-1] - t[-2]))), 1)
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
    hit = [tk for tk, v in zip(t, norm) if v >= paper.UNSTABLE_GROWTH * norm[0]]
    assert got["t_div"] == (hit[0] if hit else None)


def test_ripple_known_answers():
    t = np.arange(0, 10.0 + 1e-9, 0.01)
    alternating = np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)
    # slow sine plus an alternating +-A: the ripple is A (1 - (-1)^half / w), w = 2 half + 1
    # (the window holds half or half + 1 samples of the centre's sign), up to the sine's curvature
    half = round(0.5 * paper.RIPPLE_WINDOW / 0.01)
    w = 2 * half + 1
    got = paper.ripple(t, np.sin(0.5 * t) + 0.3 * alternating)
    assert got == pytest.approx(0.3 * (1 - (-1) ** half / w), rel=1e-3)
    # smooth: only the moving average's curvature term max|y''| h^2 (w^2 - 1) / 24
    assert paper.ripple(t, np.sin(0.5 * t)) == pytest.approx(0.25 * 0.01**2 * (w * w - 1) / 24, rel=1e-3)
    # halving the step keeps the ripple of the same chattering amplitude (TV per second doubles)
    t2 = np.arange(0, 10.0 + 1e-9, 0.005)
    alt2 = np.where(np.arange(t2.size) % 2 == 0, 1.0, -1.0)
    half2 = round(0.5 * paper.RIPPLE_WINDOW / 0.005)
    assert paper.ripple(t2, 0.3 * alt2) == pytest.approx(0.3 * (1 - (-1) ** half2 / (2 * half2 + 1)), rel=1e-12)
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
        return {"ex1_track_atan10": {"u_tv_lq": paper.SMOOTH_TV, "z1_lq": paper.BAND_MAX, "z2_lq": 0.0}}

    assert claims_table(base())[4].verdict == HOLDS                       # both at the edge: inclusive
    m = base()
    m["ex1_track_atan10"]["u_tv_lq"] = paper.SMOOTH_TV * (1 + 1e-9)
    assert claims_table(m)[4].verdict == FAILS                            # chatters
    m = base()
    m["ex1_track_atan10"]["z1_lq"] = paper.ZERO_TOL
    assert claims_table(m)[4].verdict == FAILS                            # reached 0: no band
    assert claims_table({})[0].verdict == NOT_MEASURED
    z = {"z1_lq": paper.ZERO_TOL, "z2_lq": paper.ZERO_TOL}
    assert claims_table({"ex1_stab": z, "ex1_track_sg": z})[1].verdict == HOLDS
    assert claims_table({"ex1_uncontrolled": {"growth": paper.UNSTABLE_GROWTH, "t_div": 1.0}})[0].verdict == HOLDS
    assert claims_table({"ex1_uncontrolled": {"growth": 99.0, "t_div": None}})[0].verdict == FAILS


# --- the rho analysis ---------------------------------------------------------------------

def test_chain_rule_of_example_1_matches_the_paper_by_hand(tmp_path):
    spec, ctrl = paper._prepare(paper.run_by_id("ex1_stab"))
    t = time_grid(2.0)
    rng = np.random.default_rng(5)
    x1, x2, th = (0.5 * np.sin(t + k) + 0.1 * rng.normal(size=t.size) for k in range(3))
    r = 0.3 * np.cos(t)
    z1 = x1 - r          # CR is a function of the base columns (x, r, dr, estimates, u, d): z1 = x1 - r
    alpha1 = np.sin(t) + t
    path = write_run(tmp_path / "ex1_stab.csv", 2, t, x1=x1, x2=x2, r=r, theta_v1_1=th, alpha1=alpha1,
                     rho1=lambda t: 0.2 * t)
    (series,) = paper.rho_analysis(ctrl, paper.theta_values(spec.simulation), Table.load(path))
    # alpha_1 = -c1 (x1 - r) - phi1 th + D^a r, phi1 = -0.4 x1^2; D^a x1 = x2 + phi1 theta1 (theta1 = 1);
    # D^a th = Gamma1 z1 phi1 (Gamma1 = 2)
    phi1 = -0.4 * x1 ** 2
    cr = (-30 + 0.8 * x1 * th) * (x2 + phi1) + (-phi1) * 2 * z1 * phi1
    np.testing.assert_allclose(series.chain_rule, cr, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(series.caputo, caputo_l1(t, alpha1, 0.95))
    np.testing.assert_allclose(series.rho[1:], (cr - series.caputo)[1:])
    assert np.isnan(series.rho[0])
    np.testing.assert_allclose(series.rho_hat, 0.2 * t)
    s = series.summary()
    assert s["sup_rho_hat"] == pytest.approx(0.4)


# --- figures and README --------------------------------------------------------------------

@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    scenario(out, "paper")
    return paper.analyse(out, paper.RUNS)


def test_every_figure_is_a_png_naming_its_csv_files(study):
    import matplotlib.image as mpimg

    assert study.ok, study.problems
    assert {f.fig.id for f in study.figures} == {f.id for f in paper.FIGURES}
    assert sum(1 for f in study.figures if f.fig.paper) == 15          # the paper's 15 figure captions
    for f in study.figures:
        raw = f.path.read_bytes()
        assert raw[:8] == b"\x89PNG\r\n\x1a\n"
        assert mpimg.imread(f.path).ndim == 3
        sources = parse_source(png_text(f.path)["Source"])
        assert set(sources) == {f"{r}.csv" for r in f.fig.runs}, f.fig.id
        for name, digest in sources.items():
            assert digest == paper.sha256_file(study.out_dir / "runs" / name)


def test_regenerating_a_figure_after_changing_its_csv_changes_the_hash(study, tmp_path):
    fig_def = next(f for f in paper.FIGURES if f.id == "fig02_yz2_d")
    csv_path = tmp_path / "ex1_stab.csv"
    write_run(csv_path, 2, z1=decay, z2=decay)
    first = draw_figure(fig_def, {"ex1_stab": csv_path}, tmp_path / "f.png")
    before = parse_source(png_text(first.path)["Source"])["ex1_stab.csv"]
    write_run(csv_path, 2, z1=decay, z2=lambda t: 2 * decay(t))
    second = draw_figure(fig_def, {"ex1_stab": csv_path}, tmp_path / "f.png")
    after = parse_source(png_text(second.path)["Source"])["ex1_stab.csv"]
    assert before != after == paper.sha256_file(csv_path)


def test_readme_has_every_claim_and_embeds_every_figure(study):
    text = study.readme.read_text()
    assert text == paper.render_readme(study)
    for row in study.claims:
        line = next(ln for ln in text.splitlines() if ln.startswith(f"| {row.number} | "))
        assert row.claim in line and f"**{row.verdict}**" in line
    for f in study.figures:
        assert f"![{f.fig.id}](figures/{f.fig.id}.png)" in text
    assert "## Where we differ from the paper" in text
    assert "robust-term variant" in text and "liu" not in text.lower()
    assert paper.OUTSIDE_THEOREM_1 in text
    for run in paper.RUNS:
        assert f"| {run.id} |" in text


def test_readme_lists_every_claim_not_confirmed(tmp_path):
    study = paper.analyse(tmp_path, paper.RUNS[:2])        # only two runs: most claims not measured
    text = study.readme.read_text()
    differ = text.split("## Where we differ from the paper")[1].split("\n## ")[0]
    for row in study.claims:
        assert (f"Claim {row.number}," in differ) == (row.verdict != HOLDS)
    assert "no CSV" in text                                 # the missing runs are reported


# --- the study as data -------------------------------------------------------------------

def test_the_runs_cover_the_study():
    ids = {r.id for r in paper.RUNS}
    assert {"ex1_uncontrolled", "ex1_stab", "ex1_track_sg", "ex1_track_sign", "ex1_track_atan10",
            "chua_uncontrolled", "chua_controlled"} <= ids
    assert len(ids) == len(paper.RUNS)
    sweep = {(r.a, r.h) for r in paper.RUNS if r.group == "sweep" and r.robust == "sg"}
    assert sweep == {(a, h) for a in (0.1, 0.5, 1.0, 2.0) for h in (0.01, 0.005)}
    remedy = [r for r in paper.RUNS if r.eps_min]
    assert [r.eps_min for r in remedy] == [1e-3, *paper.EPS_MIN_MORE]
    assert all(paper.OUTSIDE_THEOREM_1 in r.label for r in remedy)
    refine = [r for r in paper.RUNS if r.group == "refine"]
    assert [r.h for r in refine] == list(paper.REFINE_H) and all(r.robust == "sg" and not r.eps_min for r in refine)
    for run in paper.RUNS:
        assert "liu" not in run.label.lower()
        spec = paper.run_spec(run)
        assert spec.design.robust == (run.robust or "sg")
    for f in paper.FIGURES:
        assert "liu" not in f.caption.lower()
        assert set(f.runs) <= ids


def test_overrides_are_applied():
    s = paper.run_spec(paper.run_by_id("sweep_sg_a0p1_h0p005"))
    assert (float(s.design.a), float(s.simulation.h), s.design.robust) == (0.1, 0.005, "sg")
    if getattr(s, "integrator", None) is not None:
        assert float(s.integrator.h) == 0.005
        from fogen.design.model import build_model

        assert build_model(s).h == 0.005
    s = paper.run_spec(paper.run_by_id("chua_uncontrolled_perturbed"))
    assert float(s.simulation.x0[0]) == pytest.approx(0.8 + 1e-8, abs=1e-15)
    s = paper.run_spec(paper.Run("x", paper.EX1, r="sin(2*t)", robust="atan10", eps_min=1e-3))
    assert str(s.simulation.r) == "sin(2*t)" and s.design.robust == "atan10" and float(s.design.eps_min) == 1e-3


def test_quick_study_through_the_simulator(tmp_path):
    """End to end through fogen.simulation.simulate and the emitted C driver."""
    runs = [paper.run_by_id("ex1_stab"), paper.run_by_id("ex1_uncontrolled")]
    study = paper.run_study(tmp_path, quick=True, runs=runs, progress=False)
    errors = [o.error for o in study.outcomes.values() if o.error]
    assert not errors, errors
    assert study.metrics["ex1_stab"]["t_last"] == pytest.approx(paper.QUICK_T_END, abs=0.02)
    assert "Quick mode" in study.readme.read_text()

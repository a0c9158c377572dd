"""fogen tune: SPACE.yaml, the objective, a seeded optuna study end to end, resume."""

from __future__ import annotations

import csv
import math
import textwrap

import pytest

from support.helpers import EXAMPLES
from fogen.core.errors import FogenError, SpecError
from fogen.frontend.spec import load_spec
from fogen.sweep.config import load_space, parse_space
from fogen.sweep.evaluate import Row
from fogen.sweep.executors import InlineExecutor

pytest.importorskip("optuna")

SPEC_PATH = EXAMPLES / "paper_second_order_tracking.yaml"
SPEC = load_spec(SPEC_PATH)

SPACE = """\
seed: 5
t_end: 1
search:
  c[0]: {low: 10, high: 40, log: true}
  eta: {low: 1, high: 8}
  h: {choices: [0.01, 0.02]}
robustness:
  sampling: lhs
  N: 2
  seed: 1
  parameters:
    theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}
objective:
  tracking: 1.0
  tv_u: 0.001
  divergence: 50
"""


def space(text: str = SPACE):
    return parse_space(textwrap.dedent(text), SPEC, "space.yaml")


SAMPLED = EXAMPLES / "paper_second_order_sampled.yaml"


def test_bundled_space_example_parses():
    """The bundled space tunes the deployable design's gains (D_max included; eps_inf follows)."""
    text = (EXAMPLES / "paper_second_order_space.yaml").read_text()
    assert "fogen tune examples/paper_second_order_sampled.yaml --space" in text
    sp = load_space(EXAMPLES / "paper_second_order_space.yaml", load_spec(SAMPLED))
    assert [p.name for p in sp.search] == ["c[0]", "c[1]", "Gamma[0]", "Gamma[1]", "lambda[0]", "eta", "D_max"]
    assert all(p.log and p.low < p.high for p in sp.search)
    assert sp.robustness.method == "lhs" and sp.robustness.n == 8 and len(sp.robustness.cases()) == 8
    assert sp.objective.tv_u == 0.01 and sp.objective.sup_u == 0.001 and sp.objective.aggregate == "mean"
    assert sp.mode == "sampled"
    # the largest k0 the ranges allow leaves room for the auto boundary layer
    from fogen.fractional.stability import auto_boundary_layer

    k0 = sum(p.high for p in sp.search if p.name.startswith("c["))
    assert auto_boundary_layer(0.95, 0.01, 20.0, k0) > 0
    with pytest.raises(SpecError, match="D_max"):          # a spec without D_max cannot tune it
        load_space(EXAMPLES / "paper_second_order_space.yaml", SPEC)


BAD = {
    "not_design": ("search:\n  theta[0][0]: {low: 0.5, high: 2}\n", 2, "search.theta[0][0]", "not a design quantity"),
    "range": ("search:\n  eta: {low: 4, high: 2}\n", 2, "search.eta.high", "must be above low"),
    "gain_low": ("search:\n  c[1]: {low: 0, high: 2}\n", 2, "search.c[1].low", "must be > 0"),
    "log_flag": ("search:\n  a: {low: 1, high: 2, log: 1}\n", 2, "search.a.log", "true or false"),
    "overlap": ("search:\n  eta: {low: 1, high: 2}\nrobustness:\n  sampling: grid\n  parameters:\n    eta: [1, 2]\n",
                6, "robustness.parameters.eta", "tuned in `search`"),
    "weight": ("search:\n  eta: {low: 1, high: 2}\nobjective:\n  tv_u: -1\n", 4, "objective.tv_u", ">= 0"),
    "aggregate": ("search:\n  eta: {low: 1, high: 2}\nobjective: {aggregate: median}\n", 3, "objective.aggregate",
                  "mean, max"),
    "missing_search": ("seed: 1\n", 1, "search", "required key is missing"),
}


@pytest.mark.parametrize("name", BAD)
def test_bad_space_is_one_located_line(name):
    text, line, key, words = BAD[name]
    with pytest.raises(SpecError) as info:
        parse_space(text, SPEC, "bad.yaml")
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"bad.yaml:{line}: {key}:"), message
    assert words in message, message


def test_cli_bad_space_exit_2_nothing_written(tmp_path):
    import os
    import subprocess
    import sys

    from support.helpers import ROOT

    bad = tmp_path / "space.yaml"
    bad.write_text("search:\n  c[0]: {low: 5, high: 60}\n  eta: {low: 1, high: 8, log: maybe}\n")
    res = subprocess.run([sys.executable, "-m", "fogen", "tune", str(SPEC_PATH), "--space", str(bad), "--trials", "2",
                          "-o", str(tmp_path / "t")], cwd=tmp_path, capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=600)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"fogen: error: {bad}:3: search.eta.log:"), res.stderr
    assert not (tmp_path / "t").exists()


def _row(status, z1, tv, su=1.0):
    return Row("0" * 64, (), (("z1_last_quarter", z1), ("tv_u_rate", tv), ("sup_u", su), ("diverged_at", math.nan)),
               status)


def test_objective_weights_and_divergence_penalty():
    from fogen.sweep.tune import sample_score, trial_score

    sp = space()
    ok, bad = _row("ok", 0.5, 100.0), _row("diverged", math.nan, math.nan)
    assert sample_score(ok, sp) == 0.5 + 0.001 * 100.0
    assert sample_score(bad, sp) == 50
    assert trial_score([ok, bad], sp) == (0.6 + 50) / 2
    worst = space(SPACE.replace("divergence: 50", "divergence: 50\n  aggregate: max"))
    assert trial_score([ok, bad], worst) == 50
    with_u = space(SPACE.replace("divergence: 50", "divergence: 50\n  sup_u: 0.25"))
    assert sample_score(_row("ok", 0.5, 100.0, 8.0), with_u) == 0.5 + 0.001 * 100.0 + 0.25 * 8.0
    assert sample_score(_row("error", math.nan, math.nan), with_u) == 50


def _params(out_dir):
    with open(out_dir / "trials.csv", newline="") as fh:
        return [(r["trial"], r["objective"], r["c[0]"], r["eta"], r["h"]) for r in csv.DictReader(fh)]


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    from fogen.sweep.tune import run_tune

    out = tmp_path_factory.mktemp("tune") / "study"
    return run_tune(SPEC_PATH, space(), 4, out, InlineExecutor(), plots=True, progress=False)


def test_tune_end_to_end_writes_a_buildable_best_spec(tuned):
    out = tuned.out_dir
    assert tuned.trials == 4 and tuned.run_now == 4
    best = load_spec(out / "best.yaml")                     # what `fogen build` reads
    assert best.name == f"{SPEC.name}_tuned" and best.phi == SPEC.phi and best.simulation.theta == SPEC.simulation.theta
    assert float(best.design.c[0]) == tuned.best_params["c[0]"] and float(best.design.eta) == tuned.best_params["eta"]
    assert float(best.simulation.h) == tuned.best_params["h"]
    assert best.design.c[1] == SPEC.design.c[1] and best.design.Gamma == SPEC.design.Gamma
    rows = _params(out)
    assert len(rows) == 4
    objectives = [float(r[1]) for r in rows]
    assert tuned.best_value == min(objectives)
    for _, _, c0, eta, h in rows:
        assert 10 <= float(c0) <= 40 and 1 <= float(eta) <= 8 and float(h) in (0.01, 0.02)
    assert (out / "study.db").exists() and (out / "history.png").stat().st_size > 0


def test_best_value_is_the_objective_of_its_values(tuned):
    """Rerunning the best trial's cases gives the recorded objective (nothing is lost in rounding)."""
    from fogen.sweep.cases import Case
    from fogen.sweep.evaluate import Evaluator
    from fogen.sweep.tune import TUNE_METRICS, trial_score

    sp = space()
    ev = Evaluator(SPEC_PATH, t_end=sp.t_end, metrics=TUNE_METRICS)
    rows = [ev.run(Case.of({**s, **tuned.best_params})) for s in sp.robustness.cases()]
    assert trial_score(rows, sp) == tuned.best_value


def test_trial_0_is_the_spec_and_the_best_is_never_worse(tuned):
    """Trial 0 runs the spec's own gains (c[0] = 30, eta = 4, h = 0.01 here: unrounded), scored as
    the spec itself scores on the tuning samples; the best trial is at least as good."""
    from fogen.sweep.cases import Case
    from fogen.sweep.evaluate import Evaluator
    from fogen.sweep.tune import TUNE_METRICS, trial_score

    trial, objective, c0, eta, h = _params(tuned.out_dir)[0]
    assert trial == "0" and (float(c0), float(eta), float(h)) == (30.0, 4.0, 0.01)
    sp = space()
    ev = Evaluator(SPEC_PATH, t_end=sp.t_end, metrics=TUNE_METRICS)
    assert float(objective) == trial_score([ev.run(Case.of(s)) for s in sp.robustness.cases()], sp)
    assert tuned.best_value <= float(objective)


def test_start_values_are_the_specs_own():
    from fogen.frontend.spec import with_overrides
    from fogen.sweep.tune import start_values, tuned_name

    sp = space("search:\n  c[1]: {low: 0.1, high: 5}\n  Gamma[0]: {low: 1, high: 4}\n  Gamma[1]: {low: 1, high: 4}\n"
               "  lambda[0]: {low: 1, high: 4}\n  a: {low: 0.5, high: 2}\n  h: {choices: [0.02]}\n")
    assert start_values(SPEC, sp) == {"c[1]": 1.0, "Gamma[0]": 2.0, "Gamma[1]": 2.0, "lambda[0]": 2.0, "a": 1.0,
                                      "h": 0.01}
    matrix = with_overrides(SPEC, {"design.Gamma[1]": [[2, "1/2"], ["1/2", 1]]})   # not s I: the spec's stays
    assert "Gamma[1]" not in start_values(matrix, sp) and start_values(matrix, sp)["Gamma[0]"] == 2.0
    assert tuned_name("p") == "p_tuned" and tuned_name("x" * 40) == "x" * 34 + "_tuned"


def test_a_study_where_no_trial_can_run_fails_without_best_yaml(tmp_path):
    """t_end below h: every sample of every trial is an error row. It used to exit 0 with
    `best #0 objective 1000` and a best.yaml."""
    from fogen.sweep.tune import TuneFailed, run_tune

    out = tmp_path / "study"
    with pytest.raises(TuneFailed, match="no trial could run") as err:
        run_tune(SPEC_PATH, space("t_end: 0.001\nsearch:\n  eta: {low: 1, high: 8}\n"), 2, out, InlineExecutor(),
                 plots=False, progress=False)
    assert err.value.exit_code == 1 and "larger than t_end" in str(err.value)
    assert not (out / "best.yaml").exists()
    with open(out / "trials.csv", newline="") as fh:
        assert [(r["trial"], r["eta"]) for r in csv.DictReader(fh)][0] == ("0", "4.0")    # the start ran too


def test_best_spec_keeps_one_sampling_period(tmp_path):
    """A tuned h goes to simulation.h and to the spec's integrator.h; a spec whose two periods
    differ is refused before any trial (build would ship one, tune would run the other)."""
    import yaml

    from fogen.frontend.spec import parse_spec
    from fogen.sweep.tune import best_spec_data

    text = SPEC_PATH.read_text() + "integrator:\n  h: 0.01\n"
    data = best_spec_data(text, {"h": 0.02, "eta": 2.0})
    assert data["simulation"]["h"] == data["integrator"]["h"] == 0.02 and data["name"] == f"{SPEC.name}_tuned"
    assert parse_spec(yaml.safe_dump(data)).integrator.h == parse_spec(yaml.safe_dump(data)).simulation.h
    mismatched = tmp_path / "plant.yaml"
    mismatched.write_text(SPEC_PATH.read_text() + "integrator:\n  h: 0.002\n")
    (tmp_path / "space.yaml").write_text(SPACE)
    from fogen.cli import main

    assert main(["tune", str(mismatched), "--space", str(tmp_path / "space.yaml"), "--trials", "1",
                 "-o", str(tmp_path / "t")]) == 2
    assert not (tmp_path / "t").exists()


def test_resumed_study_repeats_the_uninterrupted_one(tuned, tmp_path):
    from fogen.sweep.tune import run_tune

    out = tmp_path / "study"
    first = run_tune(SPEC_PATH, space(), 2, out, InlineExecutor(), plots=False, progress=False)
    assert first.trials == 2
    second = run_tune(SPEC_PATH, space(), 4, out, InlineExecutor(), plots=False, progress=False)
    assert second.run_now == 2 and second.trials == 4
    assert _params(out) == _params(tuned.out_dir)
    again = run_tune(SPEC_PATH, space(), 4, out, InlineExecutor(), plots=False, progress=False)
    assert again.run_now == 0


def test_cli_tune_output_builds(tmp_path):
    import os
    import subprocess
    import sys

    from support.helpers import ROOT

    space_file = tmp_path / "space.yaml"
    space_file.write_text(SPACE)
    env = dict(os.environ, PYTHONPATH=str(ROOT))

    def fogen(*args):
        return subprocess.run([sys.executable, "-m", "fogen", *map(str, args)], cwd=tmp_path, capture_output=True,
                              text=True, env=env, timeout=600)

    tuned = fogen("tune", SPEC_PATH, "--space", space_file, "--trials", 2, "-o", tmp_path / "t", "--workers", 1,
                  "--no-plots")
    assert tuned.returncode == 0, tuned.stderr
    assert tuned.stderr.strip().splitlines()[-1].startswith("fogen tune: 2 trials (2 run now, 2 samples each)")
    built = fogen("build", tmp_path / "t" / "best.yaml", "-o", tmp_path / "gen")
    assert built.returncode == 0, built.stderr
    assert (tmp_path / "gen" / f"{SPEC.name}_tuned.c").exists()


def test_study_of_another_space_is_refused(tuned):
    from fogen.sweep.tune import run_tune

    with pytest.raises(FogenError, match="another spec, search space"):
        run_tune(SPEC_PATH, space(SPACE.replace("seed: 5", "seed: 6")), 5, tuned.out_dir, InlineExecutor(),
                 plots=False, progress=False)

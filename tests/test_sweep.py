"""fogen sweep: config, sampling, case hashes, metrics, the evaluator, executors
(inline, process pool, Dask LocalCluster on the loopback), a killed worker, resume."""

from __future__ import annotations

import json
import math
import os
import signal
import statistics
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from support.helpers import EXAMPLES, ROOT

pytest.importorskip("pyarrow")           # the `sweep` extra (make test installs it)

from fogen.core.errors import FogenError, SpecError
from fogen.frontend.spec import load_spec
from fogen.simulation import metrics as M
from fogen.sweep.cases import Case, canonical_json, case_hash
from fogen.sweep.config import METRICS, load_sweep, parse_sweep
from fogen.sweep.evaluate import Evaluator
from fogen.sweep.executors import InlineExecutor, PoolExecutor, chunks
from fogen.sweep.quantities import QuantityError, apply_values, parse_quantity
from fogen.sweep.results import MANIFEST, read_records
from fogen.sweep.run import run_sweep
from fogen.sweep.sampling import Domain, sample

SPEC_PATH = EXAMPLES / "paper_second_order_tracking.yaml"
SPEC = load_spec(SPEC_PATH)

SMALL = """\
sampling: lhs
N: 6
seed: 4
t_end: 1
parameters:
  theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}
  x0[0]: {distribution: normal, mean: 0.5, sd: 0.1}
  d_scale: [0.5, 2]
"""


def config(text: str = SMALL, source: str = "s.yaml"):
    return parse_sweep(textwrap.dedent(text), SPEC, source)


def strip(records):
    """Rows without the wall time (the only field that depends on the machine's load)."""
    return [json.dumps({k: v for k, v in r.items() if k != "seconds"}, sort_keys=True, default=repr)
            for r in records]


# --- config -----------------------------------------------------------------------------

def test_bundled_sweep_example_parses():
    """The bundled sweep is made for the deployable design (its comment's command line)."""
    text = (EXAMPLES / "paper_second_order_sweep.yaml").read_text()
    assert "fogen sweep examples/paper_second_order_sampled.yaml --over" in text
    cfg = load_sweep(EXAMPLES / "paper_second_order_sweep.yaml", load_spec(EXAMPLES / "paper_second_order_sampled.yaml"))
    assert cfg.sampling.method == "lhs" and cfg.sampling.n == 64 and cfg.sampling.seed == 1
    assert cfg.t_end == 40.0 and cfg.metrics == METRICS and cfg.mode == "sampled"
    assert cfg.chatter.threshold == 100 and cfg.chatter.window == 1.0
    names = cfg.sampling.names
    assert names == ("theta[0][0]", "theta[1][0]", "x0[0]", "x0[1]", "est0.D", "d_scale")
    assert cfg.sampling.parameters[4].domain.values == (0.0, 1.0, 2.0)
    assert len(cfg.sampling.cases()) == 64


def test_grid_config_values():
    cfg = config("""\
        sampling: grid
        parameters:
          c[0]: {grid: {low: 10, high: 50, num: 5}}
          a: {grid: {low: 0.1, high: 10, num: 3, spacing: log}}
          h: [0.01, 0.005]
        metrics: [z1_last_quarter]
        """)
    c0, a, h = (p.domain.values for p in cfg.sampling.parameters)
    assert c0 == (10.0, 20.0, 30.0, 40.0, 50.0)
    assert a[0] == 0.1 and a[2] == 10.0 and math.isclose(a[1], 1.0, rel_tol=1e-12)
    assert h == (0.01, 0.005)
    assert cfg.sampling.size == 30 and len(cfg.sampling.cases()) == 30
    assert cfg.metrics == ("z1_last_quarter", "diverged_at")     # diverged_at always recorded
    assert cfg.t_end is None                                      # the spec's
    # in YAML flow style a name with brackets must be quoted
    flow = config('sampling: grid\nparameters: {"theta[0][0]": [1, 2], eta: [3]}\n')
    assert flow.sampling.names == ("theta[0][0]", "eta") and flow.sampling.size == 2


BAD = {
    # name: (text, line, key, words in the message)
    "syntax": ("sampling: [lhs\n", 2, None, "YAML syntax error"),
    "sampling": ("sampling: grd\nparameters:\n  c[0]: [1]\n", 1, "sampling", "expected one of grid, random, lhs"),
    "unknown_top": ("sampling: grid\nsampling_seed: 1\nparameters:\n  c[0]: [1]\n", 2, "sampling_seed",
                    "unknown key"),
    "quantity": ("sampling: grid\nparameters:\n  thet[0][0]: [1]\n", 3, "parameters.thet[0][0]",
                 "unknown quantity 'thet[0][0]'"),
    "index": ("sampling: grid\nparameters:\n  c[0]: [1]\n  theta[2][0]: [1]\n", 4, "parameters.theta[2][0]",
              "out of range"),
    "inner_index": ("sampling: grid\nparameters:\n  theta[1][1]: [1]\n", 3, "parameters.theta[1][1]",
                    "theta[1] has indices 0..0"),
    "normal_gain": ("sampling: lhs\nN: 4\nparameters:\n  x0[0]: [1]\n  c[0]: {distribution: normal, mean: 1, sd: 1}\n",
                    5, "parameters.c[0].distribution", "loguniform"),
    "grid_of_distribution": ("sampling: grid\nparameters:\n  x0[0]: {distribution: uniform, low: 0, high: 1}\n",
                             3, "parameters.x0[0]", "cannot be gridded"),
    "missing_N": ("sampling: lhs\nparameters:\n  x0[0]: [1]\n", 1, "N", "required key is missing"),
    "grid_N": ("sampling: grid\nN: 3\nparameters:\n  x0[0]: [1]\n", 2, "N", "not used with sampling: grid"),
    "N_fraction": ("sampling: random\nN: 2.5\nparameters:\n  x0[0]: [1]\n", 2, "N", "integer >= 1"),
    "negative_gain": ("sampling: grid\nparameters:\n  eta: [1,\n    -2]\n", 4, "parameters.eta[1]", "must be > 0"),
    "log_low": ("sampling: random\nN: 2\nparameters:\n  eta: {distribution: loguniform, low: 0, high: 1}\n",
                4, "parameters.eta.low", "low > 0"),
    "typo_in_distribution": ("sampling: random\nN: 2\nparameters:\n  x0[0]: {distribution: uniform, low: 0, hi: 1}\n",
                             4, "parameters.x0[0].hi", "did you mean 'high'"),
    "h_beyond_t_end": ("sampling: grid\nt_end: 1\nparameters:\n  h: [0.01, 2]\n", 4, "parameters.h", "larger than t_end"),
    "metric": ("sampling: grid\nparameters:\n  x0[0]: [1]\nmetrics: [z1_last_quarter,\n  sup_x]\n", 5, "metrics[1]",
               "expected one of"),
    "duplicate": ("sampling: grid\nparameters:\n  x0[0]: [1]\n  x0[0]: [2]\n", 4, "parameters.x0[0]", "duplicate key"),
    "empty_list": ("sampling: grid\nparameters:\n  x0[0]: []\n", 3, "parameters.x0[0]", "empty"),
    "no_parameters": ("sampling: grid\nparameters: {}\n", 2, "parameters", "non-empty mapping"),
    "chatter": ("sampling: grid\nparameters:\n  x0[0]: [1]\nchatter: {window: 0}\n", 4, "chatter.window", "> 0"),
}


@pytest.mark.parametrize("name", BAD)
def test_bad_sweep_config_is_one_located_line(name):
    text, line, key, words = BAD[name]
    with pytest.raises(SpecError) as info:
        parse_sweep(text, SPEC, "bad.yaml")
    message = str(info.value)
    assert "\n" not in message
    where = f"bad.yaml:{line}:" + (f" {key}:" if key else "")
    assert message.startswith(where), message
    assert words in message, message


def fogen_cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "fogen", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, env=env, timeout=600)


def test_a_huge_sweep_file_is_refused_after_a_bounded_read(tmp_path):
    """A sweep file is read as specs are (fogen.frontend.spec.read_text_file): with a bound."""
    huge = tmp_path / "huge.yaml"
    with open(huge, "wb") as fh:
        fh.truncate(1 << 30)                 # 1 GiB of NULs, sparse
    with pytest.raises(SpecError, match="sweep is too large"):
        load_sweep(huge, SPEC)


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.exists("/dev/zero"), reason="no FIFOs or /dev/zero")
def test_sweep_file_that_is_a_fifo_or_a_device_is_refused_at_once(tmp_path):
    """Issue 17 item 16: --over a FIFO blocked forever (the open waits for a writer); a
    device never ends. Both are refused before they are read, as specs are."""
    fifo = tmp_path / "sweep.fifo"
    os.mkfifo(fifo)
    for path, kind in ((fifo, "a FIFO"), ("/dev/zero", "a character device")):
        with pytest.raises(SpecError, match=f"cannot read sweep file: it is {kind}"):
            load_sweep(path, SPEC)


def test_cli_bad_sweep_file_exit_2_nothing_written(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("sampling: lhs\nN: 4\nparameters:\n  theta[5][0]: [1]\n")
    out = tmp_path / "out"
    res = fogen_cli("sweep", SPEC_PATH, "--over", bad, "-o", out, "--workers", 1, cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"fogen: error: {bad}:4: parameters.theta[5][0]:"), res.stderr
    assert not out.exists()


def test_cli_sweep_then_resume(tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(SMALL)
    out = tmp_path / "out"
    first = fogen_cli("sweep", SPEC_PATH, "--over", sweep, "-o", out, "--workers", 1, "--csv", "--no-plots",
                      cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    last = first.stderr.strip().splitlines()[-1]
    assert last.startswith("fogen sweep: 6 cases (0 resumed, 6 run) on pool(1)") and "\r" not in first.stderr
    assert f"wrote {out / 'results.csv'}" in first.stdout
    refused = fogen_cli("sweep", SPEC_PATH, "--over", sweep, "-o", out, cwd=tmp_path)
    assert refused.returncode == 2 and "--resume" in refused.stderr
    results = os.stat(out / "results.parquet").st_ino
    resumed = fogen_cli("sweep", SPEC_PATH, "--over", sweep, "-o", out, "--workers", 1, "--resume", "--no-plots",
                        cwd=tmp_path)
    assert resumed.returncode == 0 and "(6 resumed, 0 run)" in resumed.stderr
    # nothing left to run: it says so and rewrites nothing (an atomic rewrite would be a new inode)
    assert "nothing left to run" in resumed.stderr and not resumed.stdout
    assert os.stat(out / "results.parquet").st_ino == results


# --- sampling ---------------------------------------------------------------------------

U01 = Domain("uniform", low=0.0, high=1.0)


def test_grid_is_the_product_first_parameter_slowest():
    a, b = Domain("choices", values=(1.0, 2.0, 3.0)), Domain("choices", values=(10.0, 20.0))
    cases = sample(["a", "b"], [a, b], "grid")
    assert [(c["a"], c["b"]) for c in cases] == [(1, 10), (1, 20), (2, 10), (2, 20), (3, 10), (3, 20)]


def test_lhs_puts_one_sample_in_each_stratum():
    n = 50
    loguniform = Domain("loguniform", low=0.1, high=10.0)
    normal = Domain("normal", mean=1.0, sd=0.5)
    cases = sample(["u", "l", "g"], [U01, loguniform, normal], "lhs", n, seed=7)
    strata_u = sorted(int(c["u"] * n) for c in cases)
    strata_l = sorted(int(math.log(c["l"] / 0.1) / math.log(100.0) * n) for c in cases)
    strata_g = sorted(int(statistics.NormalDist(1.0, 0.5).cdf(c["g"]) * n) for c in cases)
    assert strata_u == strata_l == strata_g == list(range(n))


def test_lhs_balances_choices():
    d = Domain("choices", values=(0.0, 1.0, 2.0, 3.0))
    cases = sample(["x"], [d], "lhs", 40, seed=3)
    counts = [sum(c["x"] == v for c in cases) for v in d.values]
    assert counts == [10, 10, 10, 10]


def test_seeded_sampling_reproducible_and_seed_dependent():
    domains = [U01, Domain("normal", mean=0.0, sd=1.0), Domain("choices", values=(1.0, 2.0))]
    for method in ("random", "lhs"):
        first = sample(["a", "b", "c"], domains, method, 20, seed=11)
        again = sample(["a", "b", "c"], domains, method, 20, seed=11)
        other = sample(["a", "b", "c"], domains, method, 20, seed=12)
        assert first == again and first != other


def test_random_prefix_is_stable_when_N_grows():
    short = sample(["a", "b"], [U01, U01], "random", 5, seed=2)
    long = sample(["a", "b"], [U01, U01], "random", 12, seed=2)
    assert long[:5] == short


def test_sampled_values_reproduced_in_a_fresh_interpreter():
    code = ("from fogen.sweep.sampling import Domain, sample; import json; "
            "d = [Domain('uniform', low=0.0, high=1.0), Domain('normal', mean=1.0, sd=0.5), "
            "Domain('loguniform', low=0.1, high=10.0)]; "
            "print(json.dumps(sample(['a', 'b', 'c'], d, 'lhs', 8, seed=5)))")
    out = subprocess.run([sys.executable, "-I", "-c", code], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT), PYTHONHASHSEED="123"), cwd=ROOT)
    assert out.returncode == 0, out.stderr
    here = sample(["a", "b", "c"], [U01, Domain("normal", mean=1.0, sd=0.5), Domain("loguniform", low=0.1, high=10.0)],
                  "lhs", 8, seed=5)
    assert json.loads(out.stdout) == here


def test_normal_ppf_is_symmetric_about_the_mean():
    d = Domain("normal", mean=2.0, sd=3.0)
    assert d.ppf(0.5) == 2.0
    for u in (0.1, 0.3, 0.45):
        assert math.isclose(d.ppf(u) - 2.0, 2.0 - d.ppf(1 - u), rel_tol=1e-9)
    assert math.isfinite(d.ppf(0.0))


# --- cases ------------------------------------------------------------------------------

def test_case_hash_is_sha256_of_canonical_json():
    import hashlib

    values = {"x0[0]": 0.1, "c[0]": 30, "theta[1][0]": 1.25}
    assert canonical_json(values) == '{"c[0]":30.0,"theta[1][0]":1.25,"x0[0]":0.1}'
    assert case_hash(values) == hashlib.sha256(canonical_json(values).encode()).hexdigest()
    # pinned: a change of the format would orphan every results folder
    assert case_hash(values) == "1571e61081829846fad304cdbc57c4eba4490e8adb5cbcb9d3432d885c935e84"
    assert Case.of(values).hash == Case.of(dict(reversed(list(values.items())))).hash
    assert Case.of({"c[0]": 30}).hash == Case.of({"c[0]": 30.0}).hash
    assert Case.of({"c[0]": 30.0}).hash != Case.of({"c[0]": 30.000000000000004}).hash


def test_case_hash_same_in_another_process():
    values = {"x0[0]": 0.1, "c[0]": 30.0, "theta[1][0]": 1.0 / 3.0}
    code = ("import json, sys; from fogen.sweep.cases import Case; "
            "print(Case.of(json.loads(sys.argv[1])).hash)")
    out = subprocess.run([sys.executable, "-I", "-c", code, json.dumps(values)], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT), PYTHONHASHSEED="7"), cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == Case.of(values).hash


def test_case_refuses_non_finite_values():
    with pytest.raises(ValueError):
        Case.of({"x0[0]": math.nan})


# --- quantities ---------------------------------------------------------------------------

def test_apply_values_sets_each_quantity():
    import sympy as sp

    values = {"theta[1][0]": 1.5, "x0[1]": -0.25, "est0.theta_v[1][1]": 0.5, "est0.rho[0]": 2.0, "est0.D": 3.0,
              "d_scale": 2.0, "c[0]": 12.0, "Gamma[1]": 4.0, "lambda[0]": 0.5, "eta": 8.0, "a": 0.25, "h": 0.02}
    spec = apply_values(SPEC, values, t_end=3.0)
    sim, design, R = spec.simulation, spec.design, sp.Rational
    assert sim.theta == ((1,), (R(3, 2),)) and sim.x0 == (R(1, 2), R(-1, 4))
    assert sim.initial_estimates.theta_v == ((0,), (0, R(1, 2))) and sim.initial_estimates.rho == (2,)
    assert sim.initial_estimates.D == 3 and sp.simplify(sim.d - 2 * SPEC.simulation.d) == 0
    assert design.c == (12, 1) and design.lam == (R(1, 2),) and design.eta == 8 and design.a == R(1, 4)
    assert design.Gamma[0] == SPEC.design.Gamma[0] and design.Gamma[1] == sp.ImmutableMatrix(sp.eye(2) * 4)
    assert sim.h == R(1, 50) and spec.integrator.h == R(1, 50) and spec.integrator.horizon == R(1, 50) * 10**6
    assert sim.t_end == 3
    assert SPEC.design.c == (30, 1)          # the original is untouched


def test_quantity_names_checked_against_the_spec():
    assert parse_quantity("est0.theta_v[1][1]", SPEC).index == (1, 1)
    assert parse_quantity("h", SPEC).design and not parse_quantity("theta[0][0]", SPEC).design
    for bad in ("theta[0]", "est0.theta_v[0][1]", "lambda[1]", "Gamma[2]", "x0[2]", "k", "c[-1]"):
        with pytest.raises(QuantityError):
            parse_quantity(bad, SPEC)


# --- metrics ----------------------------------------------------------------------------

def test_rolling_variation_rate_exact_on_a_ramp_then_a_square_wave():
    h = 0.01
    t = np.arange(0, 401) * h                  # 0..4 s
    u = np.where(t < 2.0, t, np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0))   # slope 1, then +-1 every step
    rate = M.rolling_variation_rate(t, u, window=1.0)
    # ramp: variation 1 per second; at t = 1 the window (0, 1] holds 100 increments of h
    k1 = int(round(1.0 / h))
    assert math.isclose(rate[k1], 1.0, rel_tol=1e-9)
    assert math.isclose(rate[k1 // 2], 0.5, rel_tol=1e-9)        # only 0.5 s covered yet
    # deep in the square wave: 100 jumps of 2 in the window -> 200 per second
    assert math.isclose(rate[-1], 200.0, rel_tol=1e-9)
    onset = M.first_crossing(t, rate, 100.0)
    assert 2.0 <= onset <= 2.5 + 1e-9                             # half the window must fill with jumps
    assert math.isnan(M.first_crossing(t, rate, 1e6))
    assert M.first_crossing(t, rate, 0.1, after=3.0) == pytest.approx(3.0)


def test_last_quarter_metrics():
    t = np.linspace(0, 8, 801)
    u = np.sin(t)
    lq = M.last_quarter(t)
    assert t[lq][0] == pytest.approx(6.0) and lq.sum() == 201
    assert M.max_abs(u, lq) == pytest.approx(np.max(np.abs(np.sin(t[t >= 6]))))
    # sin on [0, pi] varies by 2 in pi seconds
    tt = np.linspace(0, np.pi, 10001)
    assert M.total_variation_rate(tt, np.sin(tt)) == pytest.approx(2 / np.pi, rel=1e-9)


# --- the evaluator ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def evaluator():
    return Evaluator(SPEC_PATH, t_end=1.0)


def test_evaluator_row_matches_a_direct_simulation(evaluator):
    """A row is the metrics of the case's sampled closed loop (the default mode): the runtime-gain
    build of the spec with the case's gains, bit for bit; and the constant-gain build generated
    for the case's values, to rounding (docs/method.md#runtime-gains)."""
    from fogen.codegen.emit import emit
    from fogen.design.derive import derive
    from fogen.design.model import build_model, with_runtime_gains
    from fogen.simulation.simulate import simulate

    case = Case.of({"theta[1][0]": 1.2, "x0[0]": 0.4, "c[0]": 12.0, "eta": 3.0})
    row = evaluator.run(case)
    assert evaluator.mode == "sampled"
    spec = apply_values(SPEC, case.values, t_end=1.0)
    built = evaluator.build_spec(case)
    assert built.design.runtime_gains and built.design.c == SPEC.design.c      # the build: the spec's defaults
    ctrl = derive(build_model(built))
    gains = [float(g.default) for g in with_runtime_gains(build_model(spec)).gains]
    assert gains[0] == 12.0
    result = simulate(ctrl, emit(ctrl), t_end=1.0, progress=False, mode="sampled", gains=gains,
                      plant=build_model(spec).simulation)
    lq = M.last_quarter(result.t)
    assert row.status == "ok" and row.case_hash == case.hash and math.isnan(row.diverged_at)
    assert row.metric("z1_last_quarter") == M.max_abs(result.column("z1"), lq)
    assert row.metric("tv_u_rate") == M.total_variation_rate(result.t[lq], result.column("u")[lq])
    assert row.metric("sup_u") == M.max_abs(result.column("u"))
    assert row.metric("sup_est.D") == M.max_abs(result.column("D"))
    assert [m for m, _ in row.metrics] == evaluator.metric_columns()
    const = derive(build_model(spec))
    direct = simulate(const, emit(const), t_end=1.0, progress=False, mode="sampled")
    assert row.metric("z1_last_quarter") == pytest.approx(M.max_abs(direct.column("z1"), lq), rel=1e-10)
    assert row.metric("sup_u") == pytest.approx(M.max_abs(direct.column("u")), rel=1e-10)


def test_evaluator_modes(evaluator):
    joint = Evaluator(SPEC_PATH, t_end=1.0, mode="joint")
    case = Case.of({"x0[0]": 0.4})
    assert joint.context()["mode"] == "joint" and evaluator.context()["mode"] == "sampled"
    assert joint.run(case).metrics != evaluator.run(case).metrics
    assert config("mode: joint\n" + SMALL).mode == "joint" and config().mode == "sampled"
    with pytest.raises(SpecError, match="mode"):
        config("mode: implicit\n" + SMALL)


def test_refused_case_is_an_error_row_and_eps_inf_follows_the_gains(evaluator):
    """A case the spec's reader refuses is a row with status error and the reader's message:
    in the sampled example, c_1 = 80 puts k0 h^alpha beyond lambda*/2, where the auto rule of
    the boundary layer has no eps_inf."""
    ev = Evaluator(EXAMPLES / "paper_second_order_sampled.yaml", t_end=0.5)
    row = ev.run(Case.of({"c[0]": 80.0}))            # k0 h^alpha beyond lambda*/2: no eps_inf exists
    assert row.status == "error" and "boundary_layer" in row.message
    assert all(math.isnan(v) for _, v in row.metrics)
    # a valid case: its eps_inf is the auto rule's at the case's D_max and k0 (not the spec's 0.467),
    # so the row is the constant build generated for the case's values
    from fogen.codegen.emit import emit
    from fogen.design.derive import derive
    from fogen.design.model import build_model
    from fogen.simulation.simulate import simulate

    case = Case.of({"c[0]": 20.0, "D_max": 10.0})
    ok = ev.run(case)
    spec = ev.case_spec(case)
    model = build_model(spec)
    assert ok.status == "ok" and float(model.eps_min) not in (0.0, 0.467)
    const = derive(model)
    direct = simulate(const, emit(const), t_end=0.5, progress=False, mode="sampled")
    assert ok.metric("sup_u") == pytest.approx(M.max_abs(direct.column("u")), rel=1e-10)
    assert ok.metric("sup_est.D") == pytest.approx(M.max_abs(direct.column("D")), rel=1e-10)


def test_diverged_run_is_a_row_not_an_exception(evaluator):
    row = evaluator.run(Case.of({"x0[0]": 50.0, "theta[0][0]": -5.0}))
    assert row.status == "diverged" and "beyond" in row.message
    assert 0 < row.diverged_at < 1.0
    assert math.isnan(row.metric("z1_last_quarter")) and math.isnan(row.metric("tv_u_rate"))
    assert row.metric("sup_u") > 0


def test_evaluator_pickles_small_and_without_builds(evaluator):
    import pickle

    evaluator.run(Case.of({}))
    blob = pickle.dumps(evaluator)
    assert len(blob) < 4 * len(evaluator.spec_text) + 2000
    clone = pickle.loads(blob)
    assert clone.context() == evaluator.context()
    assert clone.run(Case.of({"x0[1]": 0.1})).metrics == evaluator.run(Case.of({"x0[1]": 0.1})).metrics


def test_evaluator_takes_spec_text_only_when_told():
    ev = Evaluator.from_text(SPEC_PATH.read_text(), t_end=1.0)
    assert ev.spec_hash == SPEC.spec_hash and ev.source == "<string>"
    with pytest.raises(SpecError, match="cannot read spec file"):      # a str is a path, never YAML
        Evaluator(SPEC_PATH.read_text(), t_end=1.0)


def test_a_case_whose_step_refuses_samples_is_a_step_error_row():
    """The row of a run whose step returned ERR_* (u held there) is not ok (it used to be)."""
    text = SPEC_PATH.read_text().replace("  a: 1 ", "  leakage: {sigma_theta: 1e300, kind: e}\n  a: 1 ", 1)
    assert text != SPEC_PATH.read_text()
    row = Evaluator.from_text(text, t_end=0.5).run(Case.of({}))
    assert row.status == "step_error" and "ERR_NONFINITE at 50 samples from t = 0.01" in row.message
    assert Evaluator(SPEC_PATH, t_end=0.5).run(Case.of({})).status == "ok"


def test_a_spec_path_with_newlines_is_a_path(tmp_path):
    """The evaluator used to take any string with a newline for YAML text: the reader had validated
    the file, the evaluator parsed its name as YAML (here the start of another plant) instead."""
    folder = tmp_path / "name: other_plant\nalpha: 0.5"
    folder.mkdir()
    path = folder / "spec\n.yaml"
    path.write_text(SPEC_PATH.read_text())
    for given in (path, str(path)):
        ev = Evaluator(given, t_end=1.0)
        assert ev.spec_hash == SPEC.spec_hash and ev.spec().name == SPEC.name and ev.source == str(path)


def test_chunks_group_by_design(evaluator):
    """Cases are grouped by build (h) before they are cut into tasks; the gains need no
    grouping (one runtime-gain build serves every gain)."""
    cases = [Case.of({"h": h, "c[0]": c, "x0[0]": x}) for x in (0.1, 0.2, 0.3) for c in (10.0, 20.0)
             for h in (0.01, 0.005)]
    assert len({evaluator.design_key(c) for c in cases}) == 2
    parts = chunks(evaluator, cases, 4)
    assert sorted(c.hash for part in parts for c in part) == sorted(c.hash for c in cases)
    for part in parts:
        assert len({c.values["h"] for c in part}) == 1 and len(part) <= 4
    assert len(parts) == 4                     # 6 cases per h in chunks of 4: 4 + 2, twice


# --- sweeps: inline, pool, Dask -------------------------------------------------------------

@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small sweep, in this process."""
    out = tmp_path_factory.mktemp("ref") / "sweep"
    return run_sweep(SPEC_PATH, config(), out, InlineExecutor(), plots=True, csv=True, progress=False)


def test_inline_sweep_writes_everything(reference):
    out = reference.out_dir
    assert len(reference.records) == 6 and [r["index"] for r in reference.records] == list(range(6))
    assert {r["case_hash"] for r in reference.records} == {Case.of(v).hash for v in config().sampling.cases()}
    table = read_records(out / "results.parquet")
    assert strip(table) == strip(reference.records)
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["index", "case_hash", "status"] and "sup_est.D" in header
    assert (out / "summary.md").read_text().count("\n| `") >= 3
    assert (out / "plots" / "histograms.png").stat().st_size > 0
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["context"]["spec_hash"] == SPEC.spec_hash and manifest["context"]["t_end"] == 1.0


def test_pool_gives_the_same_rows(reference, tmp_path):
    with PoolExecutor(2) as pool:
        got = run_sweep(SPEC_PATH, config(), tmp_path / "pool", pool, plots=False, progress=False)
    assert strip(got.records) == strip(reference.records)


def test_gain_sweep_builds_once_per_worker(tmp_path):
    """A sweep over gains (c, eta, Gamma, lambda) on a 2-process pool: every row reports one
    controller build in its worker (a runtime-gain build; the gains are set per case), and the
    rows are those of a run in this process."""
    from support.counting_evaluator import CountingEvaluator

    cfg = config("""\
        sampling: lhs
        N: 8
        seed: 2
        t_end: 0.5
        metrics: [z1_last_quarter, sup_u]
        parameters:
          c[0]: {distribution: loguniform, low: 5, high: 40}
          eta: {distribution: loguniform, low: 1, high: 8}
          Gamma[1]: [1, 2, 4]
          lambda[0]: {distribution: uniform, low: 1, high: 3}
        """)
    ref = run_sweep(SPEC_PATH, cfg, tmp_path / "ref", InlineExecutor(), plots=False, progress=False)
    counting = CountingEvaluator(SPEC_PATH, t_end=cfg.t_end, metrics=cfg.metrics, chatter=cfg.chatter)
    with PoolExecutor(2) as pool:
        got = run_sweep(SPEC_PATH, cfg, tmp_path / "pool", pool, plots=False, progress=False, evaluator=counting)
    reports = [r["message"].split() for r in got.records]
    assert all(rep[0] == "pid" and rep[2] == "builds" for rep in reports)
    by_worker = {}
    for rep in reports:
        by_worker.setdefault(rep[1], set()).add(int(rep[3]))
    assert 1 <= len(by_worker) <= 2 and all(counts == {1} for counts in by_worker.values()), by_worker
    assert len({r["sup_u"] for r in got.records}) == 8                 # the gains did change the runs
    without = [{k: v for k, v in r.items() if k not in ("seconds", "message")} for r in got.records]
    assert strip(without) == strip([{k: v for k, v in r.items() if k != "message"} for r in ref.records])


def test_existing_folder_needs_resume(reference, tmp_path):
    with pytest.raises(FogenError, match="--resume"):
        run_sweep(SPEC_PATH, config(), reference.out_dir, InlineExecutor(), plots=False, progress=False)


class _Stop(Exception):
    pass


def test_resume_runs_only_the_missing_cases(reference, tmp_path):
    out = tmp_path / "resumed"

    def stop_after_two(row, done):
        if done == 2:
            raise _Stop

    with pytest.raises(_Stop):
        run_sweep(SPEC_PATH, config(), out, InlineExecutor(), plots=False, progress=False, on_row=stop_after_two)
    assert not (out / "results.parquet").exists()
    saved = [r for p in (out / "rows").glob("part-*.parquet") for r in read_records(p)]
    assert len(saved) == 2                       # flushed when the sweep was cut off
    seen = []
    got = run_sweep(SPEC_PATH, config(), out, InlineExecutor(), resume=True, plots=False, progress=False,
                    on_row=lambda row, done: seen.append(row.case_hash))
    assert got.resumed == 2 and got.evaluated == 4 and len(seen) == 4
    assert not {r["case_hash"] for r in saved} & set(seen)
    assert strip(got.records) == strip(reference.records)
    again = run_sweep(SPEC_PATH, config(), out, InlineExecutor(), resume=True, plots=False, progress=False)
    assert again.evaluated == 0 and strip(again.records) == strip(reference.records)


def test_resume_refuses_other_settings(reference):
    other = config(SMALL.replace("t_end: 1", "t_end: 2"))
    with pytest.raises(FogenError, match="t_end"):
        run_sweep(SPEC_PATH, other, reference.out_dir, InlineExecutor(), resume=True, plots=False, progress=False)


def test_grid_sweep_heat_map_and_repeated_cases(tmp_path):
    cfg = config("""\
        sampling: grid
        t_end: 1
        metrics: [z1_last_quarter, sup_u]
        parameters:
          x0[0]: [0.2, 0.4, 0.2]
          theta[1][0]: [0.8, 1.2]
        """)
    seen = []
    got = run_sweep(SPEC_PATH, cfg, tmp_path / "grid", InlineExecutor(), progress=False,
                    on_row=lambda row, done: seen.append(row.case_hash))
    assert len(got.records) == 6 and len(seen) == 4            # the repeated x0 = 0.2 runs once
    assert got.records[0]["z1_last_quarter"] == got.records[4]["z1_last_quarter"]
    assert (tmp_path / "grid" / "plots" / "heatmap_z1_last_quarter.png").exists()


# --- Dask on the loopback ------------------------------------------------------------------

@pytest.fixture(scope="module")
def dask_executor():
    pytest.importorskip("distributed")
    from fogen.sweep.executors import DaskExecutor

    ex = DaskExecutor.local(2)
    yield ex
    ex.close()


def test_dask_gives_the_same_rows(reference, dask_executor, tmp_path):
    assert dask_executor.workers == 2
    addresses = dask_executor.client.scheduler_info()["workers"]
    assert all(a.startswith("tcp://127.0.0.1:") for a in addresses)
    got = run_sweep(SPEC_PATH, config(), tmp_path / "dask", dask_executor, plots=False, progress=False, chunk=2)
    assert strip(got.records) == strip(reference.records)


def _processing_starts(dask_scheduler, keys):
    """How often each task was sent to a worker, from the scheduler's transition log."""
    return {key: sum(1 for entry in dask_scheduler.story(key) if entry[0] == key and entry[2] == "processing")
            for key in keys}


def test_killed_worker_sweep_finishes_with_every_row_once(dask_executor, tmp_path):
    from support.slow_evaluator import SlowEvaluator

    text = """\
        sampling: random
        N: 16
        seed: 9
        t_end: 1
        metrics: [z1_last_quarter, sup_u]
        parameters:
          theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}
        """
    cfg = config(text)
    ref = run_sweep(SPEC_PATH, cfg, tmp_path / "ref", InlineExecutor(), plots=False, progress=False)
    client = dask_executor.client
    killed = {}

    def kill_a_busy_worker(row, done):
        if done != 3 or killed:
            return
        busy = {addr: keys for addr, keys in client.processing().items() if keys}
        assert busy, "no worker was running a task when the kill was due"
        addr = sorted(busy)[0]
        pid = client.run(os.getpid, workers=[addr])[addr]
        os.kill(pid, signal.SIGKILL)
        killed[addr] = (pid, list(busy[addr]))

    slow = SlowEvaluator(SPEC_PATH, t_end=cfg.t_end, metrics=cfg.metrics, chatter=cfg.chatter)
    got = run_sweep(SPEC_PATH, cfg, tmp_path / "killed", dask_executor, plots=False, progress=False,
                    evaluator=slow, on_row=kill_a_busy_worker)
    assert killed and all(keys for _, keys in killed.values())
    # the tasks the killed worker was running went to "processing" again (the scheduler's log)
    (lost,) = [keys for _, keys in killed.values()]
    starts = client.run_on_scheduler(_processing_starts, keys=lost)
    assert all(count >= 2 for count in starts.values()), starts
    hashes = [r["case_hash"] for r in got.records]
    assert len(hashes) == 16 and len(set(hashes)) == 16
    parts = [r for p in (tmp_path / "killed" / "rows").glob("part-*.parquet") for r in read_records(p)]
    assert len(parts) == 16                                      # every row written exactly once
    assert strip(got.records) == strip(ref.records)

"""The Python API (fogen/api.py): load_spec, build, Build.controller, simulate."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import fogen
from fogen.codegen.controller import estimate_groups as _estimate_groups
from fogen.simulation.simulate import read_csv
from support.helpers import EXAMPLES, run

ROOT = Path(__file__).resolve().parents[1]
SECOND = EXAMPLES / "paper_second_order.yaml"


@pytest.fixture(scope="module")
def second():
    return fogen.build(SECOND)


def test_exports():
    for name in ("load_spec", "build", "simulate", "verify", "example_path", "Build", "Controller", "ControllerStepError",
                 "Result", "FogenError", "SpecError", "__version__"):
        assert hasattr(fogen, name)
    assert fogen.example_path("paper_second_order") == SECOND
    with pytest.raises(AttributeError):
        fogen.no_such_name  # noqa: B018


def test_import_fogen_is_cheap():
    """`import fogen` loads no numerical package (the CLI's --version, the API on first use)."""
    proc = run([sys.executable, "-c", "import sys, fogen; print(fogen.__version__); "
                "print(sorted(m for m in ('numpy', 'sympy', 'casadi', 'matplotlib') if m in sys.modules))"])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[1] == "[]"


def test_load_spec_dict_is_read_like_the_file():
    from_file = fogen.load_spec(SECOND)
    from_dict = fogen.load_spec(yaml.safe_load(SECOND.read_text()))
    assert from_dict.spec_hash == from_file.spec_hash
    for field in ("name", "alpha", "phi", "g", "design", "precision", "simulation", "integrator"):
        assert getattr(from_dict, field) == getattr(from_file, field)
    assert fogen.load_spec(from_file) is from_file


def test_load_spec_dict_takes_numpy_and_exact_numbers():
    from fractions import Fraction

    data = yaml.safe_load(SECOND.read_text())
    data["alpha"] = np.float64(0.95)
    data["design"]["c"] = np.array([2, 2])
    data["simulation"]["h"] = Fraction(1, 100)
    spec = fogen.load_spec(data)
    assert str(spec.alpha) == "19/20" and spec.design.c == (2, 2)
    assert str(spec.simulation.h) == "1/100"


def test_load_spec_dict_errors_name_the_key():
    data = yaml.safe_load(SECOND.read_text())
    data["alpha"] = 1.5
    with pytest.raises(fogen.SpecError) as err:
        fogen.load_spec(data)
    assert err.value.key == "alpha" and err.value.file == "<dict>"
    with pytest.raises(TypeError):
        fogen.load_spec(42)


def test_build_writes_only_with_out(second, tmp_path):
    assert second.out_dir is None and second.written == []
    assert second.manifest == second.code.manifest and second.manifest.name == "paper_second_order"
    b = fogen.build(SECOND, out=tmp_path / "g")
    assert {p.name for p in b.written} == set(b.code.files)
    for name, text in b.code.files.items():
        assert (tmp_path / "g" / name).read_text() == text
    assert fogen.build(SECOND, out=tmp_path / "g").written == []          # up to date
    assert fogen.build(SECOND, precision="float").manifest.precision == "float"
    with pytest.raises(fogen.FogenError):
        fogen.build(SECOND, precision="half")


def test_first_sample_is_the_control_law(second):
    """Sample 0 uses the initial estimates: u = control_law(t, x, r, dr, est0)."""
    law = next(f for f in second.code.functions if f.name == "control_law").function
    ctrl = second.controller()
    est0 = np.array([0.3, -0.2, 0.1, 0.05, 0.4])
    for x, r, dr in (([0.5, -0.5], 0.0, 0.0), ([0.1, 0.7], 0.2, -0.3)):
        ctrl.reset(est0)
        u = ctrl.step(0.0, x, r, dr)
        expected = float(law(0.0, x, r, dr, est0)[0])
        assert ctrl.status == "OK"
        assert abs(u - expected) <= 1e-12 * max(1.0, abs(expected))


def test_refused_sample_raises_or_holds(second):
    ctrl = second.controller()
    u0 = ctrl.step(0.0, [0.5, -0.5], 0.0, 0.0)
    with pytest.raises(fogen.ControllerStepError) as err:
        ctrl.step(0.01, [np.nan, 0.0], 0.0, 0.0)
    assert err.value.status == "ERR_INPUT" and ctrl.status == "ERR_INPUT" and err.value.u == u0
    soft = second.controller(raise_on_error=False)
    u0 = soft.step(0.0, [0.5, -0.5], 0.0, 0.0)
    assert soft.step(0.01, [0.5, np.inf], 0.0, 0.0) == u0 and soft.status == "ERR_INPUT"
    assert soft.step(0.01, [0.5, -0.5], 0.0, 0.0) != u0 and soft.status == "OK"
    with pytest.raises(ValueError):
        ctrl.reset([0.0, 1.0])


@pytest.mark.parametrize("x", [[0.5], 0.5, [0.5, -0.5, 0.1], [[0.5], [-0.5]], [[0.5, -0.5]], "ab", [0.5, "x"]])
def test_step_refuses_an_x_of_another_length_or_shape(second, x):
    """n = 2: a scalar or a 1-element x used to be broadcast to both states (u computed, status OK)."""
    ctrl = second.controller()
    with pytest.raises(ValueError, match=r"\bn = 2\b"):
        ctrl.step(0.0, x)
    assert ctrl.status == "OK" and ctrl.step(0.0, (0.5, -0.5)) == second.controller().step(0.0, [0.5, -0.5])


def test_est0_and_snapshots_must_have_their_size(second):
    ctrl = second.controller()
    for est0 in ([0.0] * 4, [0.0] * 6, 0.0, np.zeros((5, 1)), np.zeros((1, 5))):
        with pytest.raises(ValueError, match="NEST = 5"):
            ctrl.reset(est0)
    with pytest.raises(ValueError, match="bytes"):
        ctrl.restore(ctrl.save()[:-1])


def test_a_scalar_x_is_taken_when_n_is_1():
    b = fogen.build(EXAMPLES / "first_order.yaml")
    assert b.controller().step(0.0, 0.3) == b.controller().step(0.0, [0.3])
    with pytest.raises(ValueError, match=r"\bn = 1\b"):
        b.controller().step(0.0, [0.3, 0.3])


def test_threads_sharing_a_controller_take_turns(second):
    """Two threads stepping one Controller: each C call sees the x its thread passed and each
    thread gets the u that call computed (without the instance lock the shared x/u buffers and
    the struct were used by both at once: 180 of 40000 calls returned the other thread's u). The
    C step is wrapped to record what it saw and to sleep inside the call (releasing the GIL, as a
    slow step would), so an unguarded overlap is all but certain; with the lock there is none."""
    import threading
    import time

    ctrl = second.controller(raise_on_error=False)
    inner = ctrl._lib._functions["step"]
    books = threading.Lock()
    inside, most, seen = [0], [0], {}

    def recording_step(c, t, x, r, dr, u):
        with books:
            inside[0] += 1
            most[0] = max(most[0], inside[0])
        x_seen = x.copy()
        time.sleep(0.0005)
        status = inner(c, t, x, r, dr, u)
        seen[(threading.get_ident(), t)] = (x_seen, float(u[0]))
        with books:
            inside[0] -= 1
        return status

    ctrl._lib._functions["step"] = recording_step
    start = threading.Barrier(2)
    got: dict = {}

    def worker(sign: float) -> None:
        start.wait()
        for k in range(40):
            x = np.array([sign * 0.5 * (1 + k / 40), -sign * 0.5])
            got[(threading.get_ident(), k * 0.01)] = (x, ctrl.step(k * 0.01, x))

    threads = [threading.Thread(target=worker, args=(s,)) for s in (1.0, -1.0)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert most[0] == 1, "two C steps ran at once on one controller"
    assert len(got) == 80 and set(got) == set(seen)
    for key, (x, u) in got.items():
        x_seen, u_seen = seen[key]
        assert np.array_equal(x_seen, x) and u == u_seen


def test_beyond_the_horizon_is_taken_not_refused():
    """BEYOND_HORIZON takes the sample (a note, not an error): step returns the new u and does not
    raise; it used to raise ControllerStepError like a refused sample."""
    data = yaml.safe_load(SECOND.read_text())
    data["integrator"] = {"horizon": 0.02}                  # 2 steps: past 10x the horizon after ~25
    ctrl = fogen.build(data).controller()
    statuses, us = [], []
    for k in range(40):
        us.append(ctrl.step(k * 0.01, [0.5, -0.5]))
        statuses.append(ctrl.status)
    assert statuses[0] == "OK" and statuses[-1] == "BEYOND_HORIZON" and set(statuses) == {"OK", "BEYOND_HORIZON"}
    assert us[-1] != us[-2]                                 # taken: the estimates moved on


def test_a_run_whose_step_refuses_samples_is_not_ok():
    """Result.status: an e-modification rate of 1e300 (no static bound: its rate scales with |z|)
    makes every step after the first ERR_NONFINITE; the run used to report nothing but a note."""
    data = yaml.safe_load(SECOND.read_text())
    data["design"]["leakage"] = {"sigma_theta": 1e300, "kind": "e"}
    res = fogen.simulate(data, t_end=0.5)
    assert res.stopped is None and res.status == "step_error"
    count, first = res.step_errors["ERR_NONFINITE"]
    assert count == 50 and first == pytest.approx(0.01)
    assert fogen.simulate(SECOND, t_end=0.5).status == "ok"


def test_no_step_without_sampling_period():
    spec = {"name": "bare", "alpha": 0.9, "phi": [["x1"]], "g": "1",
            "design": {"c": [2], "Gamma": [1], "eta": 1, "a": 1}}
    b = fogen.build(spec)
    assert not b.manifest.has("step")
    with pytest.raises(fogen.FogenError, match="sampling period"):
        b.controller()


def test_estimates_through_the_accessor_or_not_implemented(second):
    ctrl = second.controller()
    est0 = np.arange(1.0, 6.0) / 10
    ctrl.reset(est0)
    if ctrl._accessor is None:
        with pytest.raises(NotImplementedError, match="accessor"):
            ctrl.estimates  # noqa: B018
        return
    got = ctrl.estimates
    assert list(got) == ["theta_v1", "theta_v2", "rho", "D"]
    assert np.array_equal(np.hstack(list(got.values())), est0)
    assert type(got["D"]) is float and got["D"] == est0[-1]            # one estimate: a Python float
    assert got["theta_v2"].shape == (2,) and got["rho"].shape == (1,)   # a group: an array, even of one


def test_result_estimates_are_the_controllers_shapes_with_a_node_axis(second):
    res = fogen.simulate(SECOND, t_end=0.2)
    ctrl = second.controller()
    for key, value in ctrl.estimates.items():
        assert res.estimates[key].shape == (len(res.t), *np.shape(value)), key
    assert np.array_equal(res.estimates["D"], res.column("D"))


def test_one_line_reprs(second, tmp_path):
    ctrl = second.controller()
    res = fogen.simulate(SECOND, t_end=0.2)
    written = fogen.build(SECOND, out=tmp_path / "out")
    for obj, words in ((second, ["fogen.Build paper_second_order", "n = 2", "double", "not written"]),
                       (written, ["files written to", str(tmp_path / "out")]),
                       (ctrl, ["fogen.Controller paper_second_order", "5 estimates", "h = 0.01", "status OK"]),
                       (res, ["fogen.Result paper_second_order", "sampled", f"{len(res.t)} rows", "ok"])):
        text = repr(obj)
        assert "\n" not in text and len(text) < 200 and all(w in text for w in words), text


@pytest.mark.parametrize("spec", ["paper_second_order", "chua_hartley", "fourth_order_vector"])
def test_estimate_groups_partition_the_layout(spec):
    b = fogen.build(EXAMPLES / f"{spec}.yaml")
    m = b.derivation.model
    groups = _estimate_groups(b.manifest)
    assert list(groups) == [f"theta_v{i}" for i in range(1, m.n + 1)] + (["rho"] if m.n > 1 else []) + ["D"]
    assert [len(groups[f"theta_v{i}"]) for i in range(1, m.n + 1)] == list(m.q)
    assert len(groups.get("rho", [])) == m.n - 1 and len(groups["D"]) == 1
    assert sum(groups.values(), []) == list(range(b.manifest.sizes["NEST"]))


def test_simulate_equals_the_cli(tmp_path):
    res = fogen.simulate(SECOND, t_end=1.0)
    proc = run([sys.executable, "-m", "fogen.cli", "simulate", SECOND, "--t-end", "1", "--no-plots",
                "-o", tmp_path])
    assert proc.returncode == 0, proc.stderr
    columns, data = read_csv(tmp_path / "paper_second_order.csv")
    assert columns == res.columns
    assert np.array_equal(data, res.data)
    n = 2
    assert res.x.shape == (len(res.t), n) and res.z.shape == (len(res.t), n)
    assert res.alpha.shape == (len(res.t), n - 1) and res.est.shape == (len(res.t), 5)
    assert np.array_equal(res.x[:, 1], res.column("x2")) and np.array_equal(res.u, res.column("u"))
    assert np.array_equal(res.estimates["theta_v2"], np.column_stack([res.column("theta_v2_1"),
                                                                      res.column("theta_v2_2")]))
    assert res.t[-1] == pytest.approx(1.0) and res.stopped is None


def test_simulate_options_are_validated():
    with pytest.raises(fogen.FogenError):
        fogen.simulate(SECOND, t_end=-1.0)
    with pytest.raises(fogen.FogenError):
        fogen.simulate(SECOND, robust="nope")


def test_to_pandas():
    pd = pytest.importorskip("pandas")
    res = fogen.simulate(SECOND, t_end=0.2)
    frame = res.to_pandas()
    assert isinstance(frame, pd.DataFrame) and list(frame.columns) == res.columns
    assert np.array_equal(frame.to_numpy(), res.data)


def test_save_writes_the_format_of_the_suffix(tmp_path):
    from fogen.simulation.outputs import read_log

    res = fogen.simulate(SECOND, t_end=0.2)
    for suffix in ("csv", "npz", "parquet"):
        path = res.save(tmp_path / f"run.{suffix}")
        columns, data = read_log(path)
        assert columns == res.columns and np.array_equal(data, res.data)
    with pytest.raises(ValueError, match="names no format"):
        res.save(tmp_path / "run.xlsx")


def test_plot_returns_figures_without_pyplot(tmp_path):
    """In a fresh process: Figures come back, pyplot is never imported, the backend setting is
    untouched (read raw: matplotlib.get_backend() itself imports pyplot to resolve it)."""
    code = (
        "import sys, matplotlib; raw = lambda: dict.__getitem__(matplotlib.rcParams, 'backend'); "
        "before = raw(); import fogen; "
        f"res = fogen.simulate({str(SECOND)!r}, t_end=0.2); figs = res.plot(); "
        "from matplotlib.figure import Figure; "
        "assert sorted(figs) == ['control', 'errors', 'estimates', 'states'], figs; "
        "assert all(isinstance(f, Figure) and f.axes for f in figs.values()); "
        "assert 'matplotlib.pyplot' not in sys.modules; "
        "assert raw() is before or raw() == before, (before, raw()); "
        f"figs['states'].savefig({str(tmp_path / 's.png')!r}); print('ok')")
    proc = run([sys.executable, "-c", code])
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_readme_example_runs(tmp_path):
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Python API.*?```python\n(.*?)```", text, re.S)
    assert block, "README has a Python API example"
    assert not (tmp_path / "examples").exists()             # from any folder (issue 17)
    proc = run([sys.executable, "-c", block.group(1)], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "api" / "states.png").is_file()
    assert (tmp_path / "out" / "api" / "paper_second_order" / "paper_second_order.c").is_file()


def test_verify_is_the_cli_s_checks():
    """fogen.verify: the checks fogen verify prints, the closed-loop run last; a spec whose own
    loop diverges (an actuator below the disturbance) does not pass."""
    import yaml

    report = fogen.verify(EXAMPLES / "paper_second_order_sampled.yaml", points=5)
    assert report.passed and [c.verdict for c in report.checks] == ["ok"] * 4 + ["warn"]
    assert report.checks[-1].name.startswith("closed-loop run") and report.warned == [report.checks[-1]]
    data = yaml.safe_load((EXAMPLES / "paper_second_order_sampled.yaml").read_text())
    data["actuator"] = {"u_max": 1}
    data["simulation"]["t_end"] = 20
    weak = fogen.verify(data, points=5)
    assert not weak.passed and [c.verdict for c in weak.checks] == ["ok", "ok", "ok", "ok", "fail"]
    assert "the run stops at t = 11.7" in weak.checks[-1].line()

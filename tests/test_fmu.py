"""fogen fmu: FMI 2.0 / 3.0 co-simulation FMUs of the controller and of the plant, checked
through FMPy (validation, its own rebuild from sources/, FMU2Slave / FMU3Slave as the master),
against `fogen simulate --mode sampled` and the Python API's Controller.

The FMUs are exported once per module (the `made` fixture): paper_second_order_sampled and
chua_hartley, FMI 2 and 3, double and float, with their plant FMUs; a runtime-gain build (FMI 2
and 3) and an on-target D^alpha r build."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml

fmpy = pytest.importorskip("fmpy")
from fmpy.build import build_platform_binary  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

import fogen  # noqa: E402
from fogen.cli import main as fogen_main  # noqa: E402
from fogen.fmu.export import export, fingerprint  # noqa: E402
from fogen.fmu.interface import token  # noqa: E402
from fogen.fmu.package import platform_folder  # noqa: E402
from fogen.fmu.sources import fmi_header_dir  # noqa: E402
from fogen.simulation.simulate import read_csv  # noqa: E402
from support.fmu import FMICallException, Slave, closed_loop, replay  # noqa: E402
from support.helpers import COMPILERS, EXAMPLES, ROOT, c_source, run  # noqa: E402

SPECS = {"paper": EXAMPLES / "paper_second_order_sampled.yaml", "chua": EXAMPLES / "chua_hartley.yaml"}
#: (spec, fmi, precision, variant): variant "" = with the plant FMU, "gains" = runtime gains,
#: "on-target" = D^alpha r from the samples of r
KEYS = ([(s, v, p, "") for s in SPECS for v in (2, 3) for p in ("double", "float")]
        + [("paper", 2, "double", "gains"), ("paper", 3, "double", "gains"), ("paper", 3, "double", "on-target")])


@pytest.fixture(scope="module")
def builds():
    """One derivation and emission per (spec, precision, runtime gains)."""
    wanted = {(s, p, v == "gains") for s, _, p, v in KEYS}
    return {key: fogen.build(SPECS[key[0]], precision=key[1], runtime_gains=key[2]) for key in sorted(wanted)}


@pytest.fixture(scope="module")
def made(builds, tmp_path_factory):
    """key -> {"controller": ExportedFmu, "plant": ExportedFmu (variant "")}."""
    root = tmp_path_factory.mktemp("fmus")

    def one(key):
        spec, fmi, precision, variant = key
        b = builds[(spec, precision, variant == "gains")]
        out = root / "-".join(map(str, key))
        done = export(b.derivation, b.code, out, fmi=fmi, dr="on-target" if variant == "on-target" else "exact",
                      plant=variant == "")
        return key, {f.interface.kind: f for f in done}

    with ThreadPoolExecutor(2) as pool:
        return dict(pool.map(one, KEYS))


@pytest.fixture(scope="module")
def sampled_csv(tmp_path_factory):
    """`fogen simulate --mode sampled` of the paper's sampled spec: (columns, rows) at the samples,
    for dr exact and on-target."""
    out = tmp_path_factory.mktemp("simulate")
    runs = {}
    for dr in ("exact", "on-target"):
        folder = out / dr
        assert fogen_main(["simulate", str(SPECS["paper"]), "--mode", "sampled", "--dr", dr, "--no-plots", "-q",
                           "-o", str(folder)]) == 0
        csv = folder / "paper_second_order_sampled.csv"
        assert json.loads(Path(f"{csv}.json").read_text())["logged"] == "samples"
        runs[dr] = read_csv(csv)
    return runs


def _columns(data, *names):
    return np.column_stack([data[1][:, data[0].index(n)] for n in names]) if len(names) > 1 \
        else data[1][:, data[0].index(names[0])]


# -- the archive and its modelDescription -----------------------------------------------------

@pytest.mark.parametrize("key", KEYS, ids=lambda k: "-".join(map(str, k)))
def test_fmpy_validation_reports_no_problems(made, key):
    for fmu in made[key].values():
        assert validate_fmu(str(fmu.path)) == [], fmu.path


@pytest.mark.parametrize("key", [("paper", 2, "double", ""), ("paper", 3, "float", ""), ("paper", 3, "double", "gains"),
                                 ("paper", 3, "double", "on-target")], ids=lambda k: "-".join(map(str, k)))
def test_model_description_states_the_contract(made, builds, key):
    spec, fmi, precision, variant = key
    manifest = builds[(spec, precision, variant == "gains")].manifest
    fmu = made[key]["controller"]
    md = fmpy.read_model_description(str(fmu.path))
    assert md.fmiVersion == f"{fmi}.0" and md.guid == fmu.token
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False
    assert float(md.defaultExperiment.stepSize) == manifest.h
    assert "One-step convention" in md.description and "[t_k, t_k + h)" in md.description
    by = {c: [v.name for v in md.modelVariables if v.causality == c] for c in ("input", "output", "parameter")}
    states = [f"x[{i}]" for i in range(1, manifest.sizes["NX"] + 1)]
    assert by["input"] == states + (["r"] if variant == "on-target" else ["r", "dr"])
    assert by["output"] == ["u", "status", *(s.name for s in sorted(manifest.estimates, key=lambda s: s.index))]
    status = next(v for v in md.modelVariables if v.name == "status")
    assert status.type == ("Integer" if fmi == 2 else "Int32")
    tunable = [v.name for v in md.modelVariables if v.variability == "tunable"]
    lower = {g.name for g in manifest.gains if g.block and g.block[1] > g.block[2]}
    assert tunable == [g.name for g in manifest.gains if g.name not in lower]
    assert "t0" in by["parameter"] and all(f"est0.{s.name}" in by["parameter"] for s in manifest.estimates)
    outputs = {u.variable.name: u for u in md.outputs}
    assert set(outputs) == set(by["output"]) and all(u.dependencies == [] for u in outputs.values())
    with zipfile.ZipFile(fmu.path) as zf:
        names = set(zf.namelist())
    assert f"binaries/{platform_folder(fmi)}/{manifest.name}.so" in names     # linux64 / x86_64-linux here
    assert {f"sources/{manifest.name}.c", f"sources/{manifest.name}.h", f"sources/fmi{fmi}Functions.h"} <= names
    assert ("sources/buildDescription.xml" in names) == (fmi == 3)


def test_plant_model_description(made, builds):
    manifest = builds[("paper", "double", False)].manifest
    md = fmpy.read_model_description(str(made[("paper", 2, "double", "")]["plant"].path))
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["u", "d_scale"]
    assert [v.name for v in md.modelVariables if v.causality == "output"] == ["x[1]", "x[2]"]
    params = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert params == {"t0": 0.0, "x0[1]": 0.5, "x0[2]": -0.5, **{s.name: 1.0 for s in manifest.theta}}
    initial = {u.variable.name: [d.name for d in u.dependencies] for u in md.initialUnknowns}
    assert initial == {"x[1]": ["x0[1]"], "x[2]": ["x0[2]"]}


def test_token_is_derived_from_the_build(made, builds, tmp_path):
    b = builds[("paper", "double", False)]
    again = export(b.derivation, b.code, tmp_path, fmi=2, plant=True)
    first = made[("paper", 2, "double", "")]
    assert [f.token for f in again] == [first["controller"].token, first["plant"].token]
    with zipfile.ZipFile(again[0].path) as a, zipfile.ZipFile(first["controller"].path) as b0:
        assert a.read("modelDescription.xml") == b0.read("modelDescription.xml")
        assert a.namelist() == b0.namelist()
    assert first["controller"].token == token(b.code.manifest.build_hash, "controller", 2, False, fingerprint())
    tokens = {f.token for fmus in made.values() for f in fmus.values()}
    assert len(tokens) == sum(len(fmus) for fmus in made.values())     # another build, kind or option: another


def test_a_wrong_guid_is_refused(made):
    path = made[("paper", 2, "double", "")]["controller"].path
    with pytest.raises(Exception, match="instantiate"):
        Slave(path, guid="{00000000-0000-0000-0000-000000000000}")


@pytest.mark.parametrize("compiler", [c for c in COMPILERS if not c.startswith("arm")])
def test_fmu_c_is_warning_free_under_the_strict_flags(made, compiler, tmp_path):
    """The FMU's own C (model, FMI glue, plant integrator; the controller's is checked with the
    emitted C) under each compiler of the registry with its strict flags, -Werror; the FMI
    headers as system headers."""
    if shutil.which(COMPILERS[compiler][0]) is None:
        pytest.skip(f"{COMPILERS[compiler][0]} not installed")
    for key in [("paper", 3, "float", ""), ("paper", 2, "double", "gains"), ("paper", 3, "double", "on-target")]:
        for kind, fmu in made[key].items():
            folder = tmp_path / "-".join(map(str, key)) / kind
            with zipfile.ZipFile(fmu.path) as zf:
                zf.extractall(folder)
            (folder / "fmi").mkdir()
            for header in (folder / "sources").glob("fmi[23]*.h"):      # third party: system headers
                header.rename(folder / "fmi" / header.name)
            ours = [c for c in (folder / "sources").glob("*.c") if c.name != f"{fmu.interface.name}.c"]
            assert len(ours) == (3 if kind == "plant" else 2)
            for c in ours:
                res = run([*COMPILERS[compiler], "-isystem", folder / "fmi", "-c", c, "-o", tmp_path / "x.o"])
                assert res.returncode == 0 and not res.stderr.strip(), f"{c.name}: {res.stderr}"


# -- the same outputs as fogen simulate --mode sampled ------------------------------------------

@pytest.mark.parametrize("key", [("paper", 2, "double", ""), ("paper", 3, "double", ""),
                                 ("paper", 3, "double", "on-target")], ids=lambda k: "-".join(map(str, k)))
def test_replay_of_the_sampled_csv(made, builds, sampled_csv, key):
    """x, r (and dr) of each sample of the CSV into the controller FMU: after doStep(t_k, h) its u is
    the CSV's u at t_k (what the firmware holds on [t_k, t_k + h)), to 1e-12 relative, and so are
    the estimates."""
    on_target = key[3] == "on-target"
    data = sampled_csv["on-target" if on_target else "exact"]
    manifest = builds[("paper", "double", False)].manifest
    est = [s.name for s in sorted(manifest.estimates, key=lambda s: s.index)]
    x = _columns(data, "x1", "x2")
    r, dr, u = (_columns(data, c) for c in ("r", "dr", "u"))
    ctrl = Slave(made[key]["controller"].path)
    ctrl.start()
    assert ctrl.get("u") == [0.0]                       # before sample 0
    got = replay(ctrl, x, r, None if on_target else dr, outputs=("u", *est))
    ctrl.close()
    assert len(got) == 4001
    np.testing.assert_allclose(got[:, 0], u, rtol=1e-12, atol=1e-12 * np.max(np.abs(u)))
    expected = _columns(data, *est)
    np.testing.assert_allclose(got[:, 1:], expected, rtol=1e-12, atol=1e-12 * np.max(np.abs(expected)))


@pytest.mark.parametrize("fmi", [2, 3])
def test_closed_loop_of_the_two_fmus_matches_the_sampled_simulation(made, sampled_csv, fmi):
    """Controller FMU and plant FMU stepped by FMPy for 40 s (controller first at each t_k) give
    the x and u of `fogen simulate --mode sampled`, to 1e-9."""
    fmus = made[("paper", fmi, "double", "")]
    data = sampled_csv["exact"]
    r, dr, u = (_columns(data, c) for c in ("r", "dr", "u"))
    ctrl, plant = Slave(fmus["controller"].path, name="ctrl"), Slave(fmus["plant"].path, name="plant")
    ctrl.start()
    plant.start()
    xs, us = closed_loop(ctrl, plant, r, dr)
    for s in (ctrl, plant):
        s.close()
    assert _columns(data, "t")[-1] == pytest.approx(40.0)
    np.testing.assert_allclose(xs, _columns(data, "x1", "x2"), rtol=0, atol=1e-9)
    np.testing.assert_allclose(us, u, rtol=0, atol=1e-9)
    assert np.max(np.abs(u)) > 1.0                       # a loop that does something


def test_closed_loop_with_the_actuator_limits(tmp_path):
    """actuator u_max (in the controller's u) and rate_max (the plant FMU's actuator: |u_k - u_(k-1)|
    <= rate_max h, as the sampled driver): the two FMUs give the x of `simulate --mode sampled`, and
    the rate-limited controller u is the u the simulation held."""
    from fogen.simulation.simulate import simulate

    text = SPECS["paper"].read_text().replace("\nsimulation:\n", "\nactuator:\n  u_max: 2\n  rate_max: 50\n"
                                              "simulation:\n", 1).replace("  t_end: 40 ", "  t_end: 8 ")
    spec = tmp_path / "paper_second_order_sampled.yaml"
    spec.write_text(text)
    b = fogen.build(spec)
    ref = simulate(b.derivation, b.code, mode="sampled", samples_only=True, progress=False)
    ctrl_fmu, plant_fmu = export(b.derivation, b.code, tmp_path / "fmu", fmi=3, plant=True)
    assert "rate_max = 50.0" in fmpy.read_model_description(str(plant_fmu.path)).description
    ctrl, plant = Slave(ctrl_fmu.path), Slave(plant_fmu.path)
    ctrl.start()
    plant.start()
    xs, us = closed_loop(ctrl, plant, ref.column("r"), ref.column("dr"))
    np.testing.assert_allclose(xs, np.column_stack([ref.column("x1"), ref.column("x2")]), rtol=0, atol=1e-9)
    step = 50 * ctrl.h
    held = [us[0]]
    for u in us[1:]:
        held.append(min(max(u, held[-1] - step), held[-1] + step))
    np.testing.assert_allclose(held, ref.column("u"), rtol=0, atol=1e-9)
    assert np.max(np.abs(us)) == pytest.approx(2.0) and np.max(np.abs(np.array(held) - us)) > 0.1   # both bind


@pytest.mark.parametrize("key", [("paper", 2, "double", ""), ("chua", 3, "float", ""), ("paper", 3, "double", "gains"),
                                 ("paper", 3, "double", "on-target")], ids=lambda k: "-".join(map(str, k)))
def test_fmpy_rebuilds_from_sources_with_the_same_outputs(made, key, tmp_path, monkeypatch):
    """FMPy's own build (CMake, gcc) of sources/ without fogen's binary: the rebuilt controller
    and plant give the outputs of the exported binaries."""
    kinds = list(made[key].items())
    # fmpy runs `cmake`: the one its dependency installs beside this interpreter, if not on PATH
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")

    def rebuild(item):
        kind, fmu = item
        folder = tmp_path / kind
        with zipfile.ZipFile(fmu.path) as zf:
            zf.extractall(folder)
        shutil.rmtree(folder / "binaries")
        build_platform_binary(str(folder), build_dir=_empty(tmp_path / f"build-{kind}"))
        return kind, folder

    with ThreadPoolExecutor(2) as pool:
        rebuilt = dict(pool.map(rebuild, kinds))
    for kind, fmu in kinds:
        ours, theirs = (_exercise(Slave(fmu.path)), _exercise(Slave(fmu.path, unzip_dir=rebuilt[kind])))
        assert np.all(np.isfinite(ours)) and np.max(np.abs(ours)) > 0
        np.testing.assert_allclose(theirs, ours, rtol=1e-12, atol=0)


def _empty(path: Path) -> str:
    path.mkdir()
    return str(path)


def _exercise(s: Slave, steps: int = 300) -> np.ndarray:
    """Outputs of `steps` steps with inputs that change every step."""
    inputs = [v.name for v in s.md.modelVariables if v.causality == "input"]
    outputs = [v.name for v in s.md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
    s.start()
    rows = []
    for k in range(steps):
        s.set_values({name: 0.5 * np.sin(0.37 * k * s.h + j) for j, name in enumerate(inputs) if name != "d_scale"})
        s.step(k * s.h)
        rows.append(s.get(*outputs))
    s.close()
    return np.array(rows)


def test_the_closed_loop_example_runs(tmp_path):
    """examples/fmu_closed_loop.py: the two FMUs against fogen simulate, plotted."""
    res = subprocess.run([sys.executable, ROOT / "examples" / "fmu_closed_loop.py", SPECS["chua"], "--fmi", "3",
                          "-o", tmp_path], capture_output=True, text=True, timeout=600,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert res.returncode == 0, res.stderr
    line = next(ln for ln in res.stdout.splitlines() if "max |x - x_simulate|" in ln)
    errors = [float(part.split("=")[1].split(",")[0]) for part in line.split("max |")[1:]]
    assert len(errors) == 2 and max(errors) <= 1e-9
    assert (tmp_path / "fmu_closed_loop.png").stat().st_size > 10_000


# -- the FMI contract -------------------------------------------------------------------------

@pytest.mark.parametrize("fmi", [2, 3])
def test_tunable_gains_change_u_as_set_gains_does(made, builds, fmi):
    b = builds[("paper", "double", True)]
    ref = b.controller()
    s = Slave(made[("paper", fmi, "double", "gains")]["controller"].path)
    s.start()
    steps = 400

    def inputs(k):
        t = k * s.h
        return [0.5 * np.cos(t), -0.3 * np.sin(2 * t)], 0.2 * np.sin(t), 0.1 * np.cos(t)

    got, want, untouched = [], [], []
    plain = b.controller()
    for k in range(steps):
        if k == 150:
            s.set(c1=12.0, Gamma2_1_2=0.5)                # one set: the mirror Gamma2_2_1 follows
            ref.set_gains({"c1": 12.0, "Gamma2_1_2": 0.5})
        if k == 250:                                      # Gamma_2 = [[2, 5], [5, 2]]: not positive definite
            with pytest.raises(FMICallException) as refused:
                s.set(Gamma2_1_2=5.0)
            assert refused.value.status == 3              # fmi2Error / fmi3Error
            assert "check_gains refused" in s.messages[-1][1] and s.messages[-1][0] == 3
            assert s.get("Gamma2_1_2", "c1") == [0.5, 12.0]    # the old gains kept
        x, r, dr = inputs(k)
        s.set_values({"x[1]": x[0], "x[2]": x[1], "r": r, "dr": dr})
        s.step(k * s.h)
        got.append(s.get("u")[0])
        want.append(ref.step(k * s.h, x, r, dr))
        untouched.append(plain.step(k * s.h, x, r, dr))
    s.close()
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=0)
    assert ref.gains["Gamma2_2_1"] == 0.5
    assert np.max(np.abs(np.array(got[151:]) - untouched[151:])) > 1e-3      # the set changed u
    np.testing.assert_array_equal(got[:150], untouched[:150])


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_step_other_than_h_and_a_skipped_step_are_errors(made, fmi):
    s = Slave(made[("paper", fmi, "double", "")]["controller"].path)
    s.start()
    with pytest.raises(FMICallException):
        s.step(0.0, h=2 * s.h)
    assert "steps with h = 0.01 s only" in s.messages[-1][1]
    s.step(0.0)
    with pytest.raises(FMICallException):
        s.step(2 * s.h)                                   # step 1 starts at t0 + h
    assert "step 1 starts at t0 + k h" in s.messages[-1][1]
    s.step(s.h)
    with pytest.raises(FMICallException):
        s.set(t0=1.0)                                     # fixed: only before the end of initialization
    s.close()


@pytest.mark.parametrize("fmi", [2, 3])
def test_reset_calls_init(made, fmi):
    """fmiXReset: start values and <name>_init again: the same run twice."""
    fmus = made[("paper", fmi, "double", "")]
    s = Slave(fmus["controller"].path)
    first = _exercise_open(s, 120)
    s.reset()
    second = _exercise_open(s, 120)
    s.close()
    np.testing.assert_array_equal(first, second)
    assert np.max(np.abs(first)) > 0


def _exercise_open(s: Slave, steps: int) -> np.ndarray:
    s.start()
    out = []
    for k in range(steps):
        s.set_values({"x[1]": 0.3 * np.cos(0.5 * k * s.h), "x[2]": 0.1, "r": 0.0, "dr": 0.0})
        s.step(k * s.h)
        out.append(s.get("u", "D"))
    return np.array(out)


def test_t0_and_initial_estimates_are_parameters(made, builds):
    b = builds[("paper", "double", False)]
    s = Slave(made[("paper", 2, "double", "")]["controller"].path)
    s.start(start_time=5.0, t0=5.0, **{"est0.D": 1.5})
    assert s.get("D") == [1.5]
    est0 = np.zeros(b.manifest.sizes["NEST"])
    est0[b.manifest.estimate_index("D")] = 1.5
    ref = b.controller(est0=est0)
    for k in range(50):
        s.set_values({"x[1]": 0.2, "x[2]": -0.1 * k * s.h, "r": 0.0, "dr": 0.0})
        s.step(5.0 + k * s.h)
        assert s.get("u")[0] == ref.step(k * s.h, [0.2, -0.1 * k * s.h], 0.0, 0.0)
    s.close()


def test_a_refused_sample_is_a_warning_and_u_is_held(made, builds):
    s = Slave(made[("paper", 3, "double", "")]["controller"].path)
    s.start()
    s.set_values({"x[1]": 0.1, "x[2]": 0.2, "r": 0.0, "dr": 0.0})
    s.step(0.0)
    (u0,) = s.get("u")
    s.set(**{"x[1]": float("nan")})
    s.step(s.h)                                           # fmi3Warning: FMPy does not raise
    assert s.status() == builds[("paper", "double", False)].manifest.status["ERR_INPUT"]
    assert s.get("u") == [u0] and s.messages[-1][0] == 1 and "ERR_INPUT" in s.messages[-1][1]
    s.close()


@pytest.mark.parametrize("kind,fmi", [("controller", 2), ("controller", 3), ("plant", 2), ("plant", 3)])
def test_do_step_allocates_nothing(made, kind, fmi, tmp_path):
    """A program that counts every malloc/calloc/realloc/free of the FMU's library (it defines
    them) runs communication steps with changing inputs (3000 of the controller; 1000 of the
    plant, open loop: it diverges later): none; instantiate does allocate (the count works)."""
    fmu = made[("paper", fmi, "double", "")][kind]
    iface = fmu.interface
    with zipfile.ZipFile(fmu.path) as zf:
        lib = next(n for n in zf.namelist() if n.startswith("binaries/"))
        zf.extract(lib, tmp_path)
    inputs = [v.vr for v in iface.variables if v.causality == "input" and v.name != "d_scale"]
    first_output = next(v.vr for v in iface.variables if v.causality == "output" and not v.integer)
    src = tmp_path / "fmu_alloc.c"
    src.write_text(c_source("fmu_alloc.c", FMI=fmi, STEPS=3000 if kind == "controller" else 1000, H=repr(iface.h),
                            TOKEN=iface.token, INPUTS=", ".join(map(str, inputs)), OUTPUT=first_output))
    exe = tmp_path / "fmu_alloc"
    built = run(["gcc", "-std=c99", "-O1", "-rdynamic", "-I", fmi_header_dir(), src, "-o", exe, "-ldl", "-lm"])
    assert built.returncode == 0, built.stderr
    res = run([exe, tmp_path / lib])
    assert res.returncode == 0, res.stdout + res.stderr
    counts = dict(line.split() for line in res.stdout.splitlines())
    assert int(counts["instantiate"]) >= 1
    assert int(counts["steps"]) == 0
    assert np.isfinite(float(counts["last"])) and float(counts["last"]) != 0.0


# -- the command line and the API -------------------------------------------------------------

def _fogen(*args, cwd):
    return subprocess.run([sys.executable, "-m", "fogen", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=600, env=dict(os.environ, PYTHONPATH=str(ROOT)))


def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    fmi4 = _fogen("fmu", SPECS["paper"], "-o", out, "--fmi", "4", cwd=tmp_path)
    no_step = yaml.safe_load((EXAMPLES / "paper_second_order.yaml").read_text())
    del no_step["simulation"]
    spec = tmp_path / "no_step.yaml"
    spec.write_text(yaml.safe_dump(no_step))
    unsampled = _fogen("fmu", spec, "-o", out, cwd=tmp_path)
    no_sim = tmp_path / "no_sim.yaml"
    no_sim.write_text(yaml.safe_dump({**no_step, "integrator": {"h": 0.01}}))
    no_plant = _fogen("fmu", no_sim, "-o", out, "--plant", cwd=tmp_path)
    (tmp_path / "file").write_text("")
    unwritable = _fogen("fmu", SPECS["paper"], "-o", tmp_path / "file" / "out", cwd=tmp_path)
    for res, fragment in ((fmi4, "--fmi: invalid choice: 4"), (unsampled, "no sampling period"),
                          (unwritable, "not a directory"), (no_plant, "no `simulation` section")):
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in res.stderr
        assert res.stdout == ""
    assert "no_step.yaml" in unsampled.stderr and "simulation.h" in unsampled.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "no_sim.yaml", "no_step.yaml"]


def test_cli_writes_the_fmus_with_a_json_summary(tmp_path):
    res = _fogen("fmu", SPECS["chua"], "-o", tmp_path / "o", "--fmi", "3", "--plant", "--json", "-q", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["status"] == "ok" and summary["exit_code"] == 0 and summary["fmi"] == 3
    written = {w["kind"]: w for w in summary["written"]}
    assert set(written) == {"controller", "plant"}
    for w in written.values():
        assert Path(w["path"]).stat().st_size == w["bytes"] and validate_fmu(w["path"]) == []


def test_a_file_in_the_way_is_replaced_only_with_force(builds, tmp_path):
    b = builds[("paper", "double", False)]
    target = tmp_path / "paper_second_order_sampled.fmu"
    target.write_text("not an FMU")
    with pytest.raises(fogen.FogenError, match="not written by fogen") as refused:
        export(b.derivation, b.code, tmp_path)
    assert refused.value.exit_code == 2 and target.read_text() == "not an FMU"
    (done,) = export(b.derivation, b.code, tmp_path, force=True)
    assert validate_fmu(str(done.path)) == []
    (again,) = export(b.derivation, b.code, tmp_path)          # fogen's own FMU: replaced without force
    assert again.token == done.token and sorted(p.name for p in tmp_path.iterdir()) == [target.name]


def test_api_export_fmu_and_a_plant_without_a_simulation_section(tmp_path):
    spec = yaml.safe_load((EXAMPLES / "paper_second_order_sampled.yaml").read_text())
    del spec["simulation"]
    spec["integrator"] = {"h": 0.01}
    with pytest.raises(fogen.FogenError, match="simulation"):
        fogen.export_fmu(spec, tmp_path / "x", plant=True)
    assert not (tmp_path / "x").exists()
    (only,) = fogen.export_fmu(spec, tmp_path / "x", fmi=3)
    assert only.path == tmp_path / "x" / "paper_second_order_sampled.fmu" and validate_fmu(str(only.path)) == []
    md = fmpy.read_model_description(str(only.path))
    assert {v.name: v.start for v in md.modelVariables if v.causality == "input"}["x[1]"] == "0.0"

"""Measurement noise and quantisation (simulation.noise, --noise, fogen.simulate(noise=), the sweep's
noise_std; docs/method.md#measurement-noise): reproducible by seed, applied to what <name>_step sees
and never to the plant, the quantiser, the design rules that read the noise, and bad input."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import sympy as sp

from support.helpers import EXAMPLES, chain_spec
from support.zoh_twin import reference, zoh_loop
from fogen.codegen.binding import bind
from fogen.core.symbols import states
from fogen.codegen.emit import emit
from fogen.design.derive import derive
from fogen.design.model import build_model
from fogen.design.modifications.noise_rules import DEAD_ZONE_SIGMAS, chain_rows, noise_on_zn, noise_slope
from fogen.frontend.schema import NoiseSpec, round_up
from fogen.frontend.spec import load_spec, simulation_overrides, with_overrides
from fogen.simulation.sensor import measurement_noise
from fogen.simulation.simulate import simulate
from fogen.toolchain.cbuild import compile_shared, load

R = sp.Rational
SAMPLED = EXAMPLES / "paper_second_order_sampled.yaml"


@pytest.fixture(scope="module")
def loop():
    """The sampled preset's controller, built once; runs change only the plant's sensor."""
    spec = simulation_overrides(load_spec(SAMPLED), t_end=1)
    ctrl = derive(build_model(spec))
    return ctrl, emit(ctrl)


def _run(loop, noise: NoiseSpec | None, t_end: float = 1.0, **kw):
    ctrl, code = loop
    plant = dataclasses.replace(ctrl.model.simulation, noise=noise)
    return simulate(ctrl, code, t_end=t_end, progress=False, mode="sampled", plant=plant, **kw)


def test_same_seed_same_run_other_seed_other_run(loop):
    noise = NoiseSpec(std=(R(1, 100), R(1, 100)), seed=7)
    a, b = _run(loop, noise), _run(loop, noise)
    assert np.array_equal(a.data, b.data) and np.array_equal(a.noise, b.noise)
    other = _run(loop, dataclasses.replace(noise, seed=8))
    assert not np.array_equal(a.noise, other.noise) and np.max(np.abs(a.column("u") - other.column("u"))) > 0.1
    clean = _run(loop, None)
    assert clean.noise is None and np.max(np.abs(a.column("u") - clean.column("u"))) > 0.1
    # noise[k] is the sample's own: the same whatever the horizon (row k of the generator's stream)
    sim = dataclasses.replace(loop[0].model.simulation, noise=noise)
    np.testing.assert_array_equal(measurement_noise(sim, 300, 2)[:101], a.noise)
    assert a.noise.shape == (101, 2) and abs(np.std(measurement_noise(sim, 20000, 2)) / 0.01 - 1) < 0.02
    assert a.sensor == {"std": [0.01, 0.01], "seed": 7, "quantum": None}


@pytest.mark.parametrize("quantum", [None, R(1, 50)])
def test_noise_reaches_the_step_never_the_plant(loop, quantum):
    """Logged at every plant node: (1) the plant state x of the CSV is what a Python plant driven by
    the run's own (held) u integrates, with no noise anywhere; (2) a fresh <name>_step fed the
    logged x(k h) + noise[k], rounded to the quantum, returns exactly the run's u at every sample."""
    ctrl, code = loop
    m = ctrl.model
    noise = NoiseSpec(std=(R(1, 100), R(1, 50)), seed=3, quantum=quantum)
    res = _run(loop, noise, samples_only=False)
    S = code.manifest.substeps
    u_held = res.column("u")[::S]                       # u after each sample's step, held to the next
    rows = zoh_loop(ctrl, code, len(res.data), lambda k, t, y: float(u_held[k]))
    x = np.column_stack([res.column(f"x{i}") for i in range(1, m.n + 1)])
    assert np.max(np.abs(x - rows[:, 2:]) / np.max(np.abs(rows[:, 2:]), axis=0)) <= 1e-9
    lib = bind(load(compile_shared(code.files, f"{m.name}.c")), code.manifest)
    c, out, ref = lib.struct("ctrl"), lib.as_array([0.0]), reference(ctrl)
    assert lib.init(c, m.h, lib.as_array([float(v) for v in m.simulation.est0])) == 0
    measured = x[::S] + res.noise
    if quantum is not None:
        q = float(quantum)
        measured = q * np.floor(measured / q + 0.5)
        assert len(np.unique(measured[:, 0])) < len(measured) / 4      # the quantiser is coarse here
    for k, t in enumerate(res.t[::S]):
        lib.step(c, float(t), lib.as_array(measured[k]), *ref(float(t)), out)
        assert float(out[0]) == u_held[k], k


def test_the_quantiser_alone(loop):
    """quantum without std: the step sees x rounded to the nearest multiple of the quantum."""
    coarse = _run(loop, NoiseSpec(std=(0, 0), quantum=R(1, 10)))
    fine = _run(loop, NoiseSpec(std=(0, 0), quantum=R(1, 10**9)))
    clean = _run(loop, None)
    assert coarse.noise is None and coarse.sensor["quantum"] == 0.1
    assert np.max(np.abs(fine.column("u") - clean.column("u"))) < 1e-5
    assert np.max(np.abs(coarse.column("u") - clean.column("u"))) > 0.5


def test_joint_mode_refuses_noise(loop):
    from fogen.core.errors import FogenError

    ctrl, code = loop
    plant = dataclasses.replace(ctrl.model.simulation, noise=NoiseSpec(std=(R(1, 100),) * 2))
    for kw in (dict(mode="joint"), dict(mode="joint", solver="implicit")):
        with pytest.raises(FogenError, match="simulation.noise: .*continuous-time loop"):
            simulate(ctrl, code, t_end=0.1, progress=False, plant=plant, **kw)


def test_cli_noise_option_and_json(tmp_path, capsys):
    from fogen.cli import main

    def run(*extra):
        out = tmp_path / "_".join(extra)
        assert main(["simulate", str(SAMPLED), "-o", str(out), "--t-end", "0.5", "--no-plots", "-q", "--json",
                     *extra]) == 0
        return json.loads(capsys.readouterr().out), (out / "paper_second_order_sampled.csv").read_bytes()

    (s1, csv1), (_, csv2) = run("--noise", "1e-2", "--noise-seed", "3"), run("--noise", "0.01", "--noise-seed", "3")
    (_, csv3), (s0, csv0) = run("--noise", "1e-2", "--noise-seed", "4"), run("--noise", "0")
    assert csv1 == csv2 and csv1 != csv3 and csv1 != csv0
    assert s1["noise"] == {"std": [0.01, 0.01], "seed": 3, "quantum": None} and s0["noise"] is None
    side = json.loads((tmp_path / "--noise_1e-2_--noise-seed_3" / "paper_second_order_sampled.csv.json").read_text())
    assert side["noise"] == s1["noise"] and side["warnings"] == s1["run_warnings"]


BAD = {
    "std < 0": (["--noise=-1e-3"], None, "simulation.noise.std (option --noise): a noise std must be >= 0"),
    "std length": ([], "  noise: {std: [1e-3, 1e-3, 1e-3]}", "simulation.noise.std: expected 2 values"),
    "std entry < 0": ([], "  noise: {std: [1e-3, -1]}", "simulation.noise.std[1]: a noise std must be >= 0"),
    "quantum 0": ([], "  noise: {quantum: 0}", "simulation.noise.quantum: the quantiser's step quantum must be > 0"),
    "quantum < 0": ([], "  noise: {std: 1e-3, quantum: -1e-3}", "simulation.noise.quantum: the quantiser's step"),
    "seed": (["--noise-seed", "1.5", "--noise", "1e-3"], None, "simulation.noise.seed (option --noise-seed): the "
             "seed must be an integer"),
    "empty": ([], "  noise: {seed: 1}", "simulation.noise: give std"),
    "unknown key": ([], "  noise: {sd: 1e-3}", "simulation.noise.sd: unknown key 'sd'"),
    "joint": (["--noise", "1e-3", "--mode", "joint"], None, "simulation.noise: measurement noise and quantisation "
              "act on the samples of the sampled mode"),
    "dead zone auto without noise": ([], "DZ", "design.dead_zone: dead_zone: auto sizes the zone from the "
                                     "measurement noise"),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_noise_input(case, tmp_path, capsys):
    from fogen.cli import main

    args, noise, message = BAD[case]
    spec = SAMPLED
    if noise is not None:
        spec = tmp_path / "spec.yaml"
        text = SAMPLED.read_text()
        text = text.replace("  preset: sampled ", "  dead_zone: auto\n  preset: sampled ", 1) if noise == "DZ" else \
            text.replace("  initial_estimates:", noise + "\n  initial_estimates:", 1)
        spec.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", str(spec), "-o", str(out), "--t-end", "0.5", "--no-plots", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fogen: error: ") and message in err[0], err
    assert "Traceback" not in err[0] and not out.exists()


# --- the design rules that read the noise ---------------------------------------------------------

@pytest.mark.parametrize("n", [2, 3])
def test_chain_rows_are_the_derived_gains_at_zero_estimates(n):
    """t_n, a_n of the nominal chain are dz_n/dx and du/dx of the derived controller at x = 0, zero
    estimates, r = dr = 0 (where D_hat = 0 switches the robust term off), for a chain whose phi
    vanish to second order at 0, by central differences of the emitted graphs."""
    x = states(n)
    spec = chain_spec(n)
    spec = dataclasses.replace(spec, phi=tuple((x[i] ** 2 * x[0],) for i in range(n)))
    ctrl = derive(build_model(spec))
    code = emit(ctrl)
    fns = {f.name: f.function for f in code.functions}
    est = np.zeros(ctrl.model.n_est)

    def u_at(v):
        return float(fns["control_law"](0.0, v, 0.0, 0.0, est)[0])

    def zn_at(v):
        return float(np.array(fns["errors"](v, 0.0, 0.0, est)[0]).ravel()[-1])

    step = 1e-6
    grads = [np.array([(f(step * e) - f(-step * e)) / (2 * step) for e in np.eye(n)]) for f in (zn_at, u_at)]
    t_n, a_n = chain_rows([float(c) for c in spec.design.c])
    np.testing.assert_allclose(grads[0], t_n, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(grads[1], a_n, rtol=1e-7, atol=1e-7)
    assert -a_n[-1] == pytest.approx(sum(float(c) for c in spec.design.c))        # k0 = c_1 + ... + c_n


def test_noise_slope_minimises_its_cost():
    c, D = [30.0, 1.0], 20.0
    t_n, a_n = chain_rows(c)
    k0 = -a_n[-1]
    for std in ([1e-3, 1e-3], [1e-2, 3e-2], [1e-5, 0.0]):
        grid = np.linspace(0, 2000, 400001)
        J = (k0 * D / (k0 + grid)) ** 2 + sum(((a - grid * t) * s) ** 2 for t, a, s in zip(t_n, a_n, std))
        assert noise_slope(c, std, D) == pytest.approx(grid[np.argmin(J)], abs=0.01)
    assert noise_slope(c, [1e-2, 1e-2], D) < noise_slope(c, [1e-3, 1e-3], D)        # more noise, a gentler slope


def test_boundary_layer_and_dead_zone_follow_the_noise():
    """boundary_layer (adaptive here) takes the wider of the stability rule's and the noise-aware
    layer; dead_zone: auto is DEAD_ZONE_SIGMAS std of the noise on z_n wide, and the D_hat law is 0
    inside it (x = [0, z2]: z1 = alpha_1 = 0 at zero estimates, so z_2 = x_2)."""
    base = load_spec(SAMPLED)
    stability = build_model(base).eps_min          # the rules run when the model is built
    assert build_model(simulation_overrides(base, noise=1e-3)).eps_min == stability     # the stability rule binds
    noisy = simulation_overrides(base, noise=1e-2)
    assert build_model(noisy).eps_min == round_up(20 / noise_slope([30, 1], [1e-2, 1e-2], 20), 3) > stability
    spec = with_overrides(noisy, {"design.dead_zone": "auto"})
    model = build_model(spec)
    width = model.dead_zone_width
    assert model.dead_zone and width == round_up(DEAD_ZONE_SIGMAS * noise_on_zn([30, 1], [1e-2] * 2), 3)
    ctrl = derive(model)
    law = next(f.function for f in emit(ctrl).functions if f.name == "control_law")
    est = np.zeros(ctrl.model.n_est)
    est[-1] = 1.0

    def D_law(z2):
        return float(np.array(law(100.0, [0.0, z2], 0.0, 0.0, est)[1]).ravel()[-1])

    w = float(width)
    assert D_law(0.99 * w) == 0.0 and D_law(-0.99 * w) == 0.0 and D_law(2 * w) > 0.0 and D_law(-2 * w) > 0.0


def test_sweep_noise_std_quantity():
    from fogen.sweep.cases import Case
    from fogen.sweep.evaluate import Evaluator
    from fogen.sweep.quantities import apply_values, parse_quantity

    spec = load_spec(SAMPLED)
    assert parse_quantity("noise_std", spec).kind == "noise_std" and not parse_quantity("noise_std", spec).design
    assert apply_values(spec, {"noise_std": 0.02}).simulation.noise.std == (R(1, 50), R(1, 50))
    ev = Evaluator(SAMPLED, t_end=2.0)
    rows = {v: ev.run(Case.of({"noise_std": v})) for v in (0.0, 1e-2)}
    assert rows[0.0].status == rows[1e-2].status == "ok"
    assert rows[1e-2].metric("tv_u_rate") > 100 * rows[0.0].metric("tv_u_rate")
    joint = Evaluator(SAMPLED, t_end=0.5, mode="joint").run(Case.of({"noise_std": 1e-2}))
    assert joint.status == "error" and "simulation.noise" in joint.message

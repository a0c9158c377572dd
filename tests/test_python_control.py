"""The emitted controller inside python-control: `<name>_step` (through
fogen.Controller) as a discrete-time control.nlsys with period h, the plant as
a discrete-time nlsys that advances a fixed-memory integrator of its
right-hand side (the CasADi graph `plant_rhs`) over each sampling period
with u held, interconnected and run by control.input_output_response.

Both systems are pure functions of (state, input), as python-control
requires (it evaluates output functions more than once per step): the
controller's state is the raw `<name>_ctrl` memory (Controller.save/restore,
one byte per state entry), the plant's is x plus the integrator's memory.
The response must equal a plain loop over the same two stateful pieces."""

from __future__ import annotations

import copy

import numpy as np
import pytest

control = pytest.importorskip("control")

import fogen  # noqa: E402
from fogen.fractional.caputo import reference_signal, signal_function  # noqa: E402
from fogen.fractional.fixed_memory import FixedMemoryIntegrator, design_scheme  # noqa: E402
from support.helpers import EXAMPLES  # noqa: E402

SAMPLES = 400


@pytest.fixture(scope="module")
def loop():
    b = fogen.build(EXAMPLES / "paper_second_order_tracking.yaml")
    m = b.derivation.model
    sim = m.simulation
    rhs = next(f for f in b.code.functions if f.name == "plant_rhs").function
    theta = np.array([float(v) for v in sim.theta])
    dist = signal_function(sim.d)
    ref = reference_signal(sim.r, m.alpha)

    def f(t, x, u):
        return np.array(rhs(t, x, u, theta, float(dist(np.array([t]))[0]))).ravel()

    scheme = design_scheme(m.alpha, m.h, m.horizon, m.tol, graded_startup=False)
    return dict(build=b, model=m, f=f, scheme=scheme, x0=np.array([float(v) for v in sim.x0]),
                r=lambda t: float(ref.value(np.array([t]))[0]), dr=lambda t: float(ref.caputo(np.array([t]))[0]))


class Plant:
    """x and the integrator memory <-> one flat state vector."""

    def __init__(self, scheme, n: int, f):
        self.f, self.n = f, n
        self.template = FixedMemoryIntegrator(scheme, np.zeros(n), np.zeros(n), graded_startup=False)
        self.M, self.K = scheme.M, scheme.K
        self.size = 1 + n + 1 + 2 * n + n * (self.M + self.K)

    def pack(self, x, it) -> np.ndarray:
        if it is None:
            return np.concatenate([[0.0], x, np.zeros(self.size - 1 - self.n)])
        return np.concatenate([[1.0], x, [it.k], it.y0, it.C, it.z.ravel(), it.win.ravel()])

    def unpack(self, s):
        n, M, K = self.n, self.M, self.K
        x = np.array(s[1:1 + n])
        if s[0] == 0.0:
            return x, None
        it = copy.copy(self.template)
        it.k = int(s[1 + n])
        at = 2 + n
        it.y0 = np.array(s[at:at + n]); at += n
        it.C = np.array(s[at:at + n]); at += n
        it.z = np.array(s[at:at + n * M]).reshape(M, n); at += n * M
        it.win = np.array(s[at:at + n * K]).reshape(K, n)
        return x, it

    def advance(self, t, x, it, u, h):
        """One sampling period [t, t + h] with u held; the integrator is created at the first sample."""
        if it is None:
            it = FixedMemoryIntegrator(self.template.s, x, self.f(t, x, u), graded_startup=False)
        t_next = it.next_time()
        assert abs(t_next - (t + h)) <= 1e-9 * h, "integrator nodes are the sampling instants"
        y_pred = it.predict()
        y = it.correct(self.f(t_next, y_pred, u))
        it.commit(y, self.f(t_next, y, u))
        return y, it


def test_python_control_loop_equals_a_plain_loop(loop):
    m, h = loop["model"], loop["model"].h
    n = m.n
    plant = Plant(loop["scheme"], n, loop["f"])
    ctrl = loop["build"].controller(raise_on_error=False)
    ok = loop["build"].manifest.status["OK"]
    r, dr = loop["r"], loop["dr"]

    def ctrl_step(t, s, x):
        ctrl.restore(bytes(np.asarray(s, dtype=np.uint8)))
        u = ctrl.step(t, x, r(t), dr(t))
        return u, float(loop["build"].manifest.status[ctrl.status]), np.frombuffer(ctrl.save(), np.uint8)

    def ctrl_out(t, s, x, params):
        u, status, _ = ctrl_step(t, s, x)
        return np.array([u, status])

    def ctrl_upd(t, s, x, params):
        return ctrl_step(t, s, x)[2].astype(float)

    def plant_out(t, s, u, params):
        return np.asarray(s[1:1 + n])

    def plant_upd(t, s, u, params):
        x, it = plant.unpack(s)
        y, it = plant.advance(t, x, it, float(u[0]), h)
        return plant.pack(y, it)

    states = [f"x{i}" for i in range(1, n + 1)]
    ctrl.reset()
    c0 = np.frombuffer(ctrl.save(), np.uint8).astype(float)
    csys = control.nlsys(ctrl_upd, ctrl_out, inputs=states, outputs=["u", "status"], states=len(c0),
                         dt=h, name="controller")
    psys = control.nlsys(plant_upd, plant_out, inputs=["u"], outputs=states, states=plant.size, dt=h, name="plant")
    closed = control.interconnect([psys, csys], inplist=[], outlist=[*states, "u", "status"], dt=h)
    assert control.isdtime(closed, strict=True) and closed.dt == h

    T = np.arange(SAMPLES) * h
    X0 = np.concatenate([plant.pack(loop["x0"], None), c0])
    resp = control.input_output_response(closed, T, 0.0, X0)
    xs, us, status = resp.outputs[:n].T, resp.outputs[n], resp.outputs[n + 1]

    # the same two pieces, stateful, in a plain loop: one <name>_step per sample
    ctrl.reset()
    x, it = loop["x0"].copy(), None
    xs_ref, us_ref = [], []
    for t in T:
        xs_ref.append(x)
        u = ctrl.step(t, x, r(t), dr(t))
        assert ctrl.status == "OK"
        us_ref.append(u)
        x, it = plant.advance(t, x, it, u, h)
    xs_ref, us_ref = np.array(xs_ref), np.array(us_ref)

    assert np.all(status == ok), "every sample accepted by <name>_step"
    scale_x, scale_u = np.abs(xs_ref).max(), np.abs(us_ref).max()
    assert np.abs(xs - xs_ref).max() <= 1e-12 * scale_x
    assert np.abs(us - us_ref).max() <= 1e-12 * scale_u

    # the sampled loop tracks: over the last 0.5 s the error is a tenth of the initial one or less
    e = xs_ref[:, 0] - np.array([r(t) for t in T])
    assert np.all(np.isfinite(xs_ref)) and np.all(np.isfinite(us_ref))
    assert np.abs(e[-50:]).max() < 0.1 * abs(e[0])


def test_controller_snapshot_round_trip(loop):
    """restore(save()) continues exactly where the controller was."""
    ctrl = loop["build"].controller()
    h = ctrl.h
    x = loop["x0"]
    for k in range(10):
        ctrl.step(k * h, x, 0.0, 0.0)
    snap = ctrl.save()
    after = [ctrl.step((10 + k) * h, x * (1 + 0.01 * k), 0.0, 0.0) for k in range(5)]
    ctrl.restore(snap)
    again = [ctrl.step((10 + k) * h, x * (1 + 0.01 * k), 0.0, 0.0) for k in range(5)]
    assert after == again
    with pytest.raises(ValueError):
        ctrl.restore(snap[:-1])

"""`fogen verify`: three independent checks of a derived controller.

1. Partials. Every derived d alpha_{i-1}/d x_j and d alpha_{i-1}/d th_{v,j}
   against a Richardson-extrapolated central difference of alpha_{i-1}
   itself, with a step chosen per point.
2. Emitted C. The compiled functions (ctypes) against the sympy expressions
   evaluated in 40-digit arithmetic (mpmath), at random points.
3. Design identity (docs/method.md#design-identity). With D^alpha alpha_{i-1} replaced by its
   chain-rule value, computed here as a directional derivative (CasADi
   forward AD) of alpha_{i-1} along the closed-loop vector field,
       D^a z_i = z_{i+1} - z_{i-1} - c_i z_i + phi_{v,i}' (th_{v,i} - th_hat_{v,i}) - rho_hat_{i-1}
   (plus -s(z_n) D_hat + d for i = n).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import mpmath
import numpy as np
import sympy as sp

from fogen.codegen.casadi_graph import SympyToCasadi
from fogen.core.functions import SPEC_FUNCTIONS
from fogen.design.vocabulary import SmoothSign
from fogen.toolchain.cbuild import CFunctions, compile_shared, load
from fogen.design.derive import Controller
from fogen.codegen.emit import EmittedCode
from fogen.core.errors import FogenError

REL_TOL_PARTIALS = 1e-6
REL_TOL_C = {"double": 1e-12, "float": 1e-4}
REL_TOL_IDENTITY = 1e-9


@dataclass(frozen=True)
class CheckResult:
    name: str
    count: int          # scalar comparisons made
    worst: float        # worst relative error seen
    tol: float
    where: str          # what the worst case was
    note: str = ""      # extra figure worth printing
    applicable: bool = True   # False: the design has nothing of this kind (n = 1: no partials)

    @property
    def passed(self) -> bool:
        """At least one comparison, all within tolerance (0 comparisons never pass)."""
        return self.applicable and self.count > 0 and bool(np.isfinite(self.worst)) and self.worst <= self.tol

    def line(self) -> str:
        if not self.applicable:
            return f"n/a  {self.name}: nothing to compare" + (f" ({self.note})" if self.note else "")
        mark = "ok  " if self.passed else "FAIL"
        return (f"{mark} {self.name}: {self.count} comparisons, worst relative error "
                f"{self.worst:.2e} (tolerance {self.tol:.0e})" + (f"; {self.note}" if self.note else "")
                + ("" if self.passed else " at " + self.where))


@dataclass(frozen=True)
class VerifyReport:
    name: str
    points: int
    checks: tuple[CheckResult, ...]

    @property
    def passed(self) -> bool:
        ran = [c for c in self.checks if c.applicable]
        return bool(ran) and all(c.passed for c in ran)


class _Worst:
    """The worst relative error seen by a check, where it was, and how many comparisons."""

    def __init__(self):
        self.worst, self.where, self.count = 0.0, "", 0

    def add(self, err: float, where) -> None:
        """where: a callable giving the description (only built for a new worst case)."""
        self.count += 1
        if not err <= self.worst:          # NaN counts as worst
            self.worst, self.where = err, where()

    def result(self, name: str, tol: float, note: str = "") -> CheckResult:
        return CheckResult(name, self.count, self.worst, tol, self.where, note)


def _rel(err: float, ref: float, scale: float) -> float:
    return abs(err) / max(abs(ref), scale)


class _Sampler:
    """Random points in the space of controller inputs and plant parameters."""

    def __init__(self, ctrl: Controller, seed: int):
        self.m = ctrl.model
        self.rng = np.random.default_rng(seed)

    def point(self) -> dict[sp.Symbol, float]:
        m, rng = self.m, self.rng
        pt = {m.t: rng.uniform(0.0, 3.0), m.r: rng.uniform(-1, 1), m.dr: rng.uniform(-1, 1),
              m.d: rng.uniform(-1, 1), m.u: rng.uniform(-1, 1)}
        pt.update({x: rng.uniform(-1.5, 1.5) for x in m.x})
        pt.update({s.symbol: rng.uniform(-2, 2) for s in m.estimates})
        pt.update({s.symbol: rng.uniform(0.5, 1.5) for s in m.theta_slots})
        return pt


def _numeric(ctrl: Controller, exprs: list[sp.Expr]) -> tuple[ca.Function, list[sp.Symbol]]:
    """A CasADi function of all base variables (sorted) returning `exprs`."""
    base = sorted(ctrl.dag.base, key=sp.default_sort_key)
    sym = ca.SX.sym("b", len(base))
    conv = SympyToCasadi(ctrl.dag, {b: sym[k] for k, b in enumerate(base)}, "double")
    for s in ctrl.dag.needed(exprs):
        conv(s)
    return ca.Function("probe", [sym], [ca.vertcat(*[conv(e) for e in exprs])]), base


def check_partials(ctrl: Controller, points: int, seed: int) -> CheckResult:
    m = ctrl.model
    cases = []   # (k of alpha_k, variable, derived partial, label)
    for (k, j), e in ctrl.dalpha_dx.items():
        cases.append((k, m.x[j - 1], e, f"d alpha{k}/d x{j}"))
    for (k, j), vec in ctrl.dalpha_dtheta.items():
        for q, e in enumerate(vec):
            cases.append((k, m.theta_hat_v[j - 1][q], e, f"d alpha{k}/d {m.theta_hat_v[j - 1][q]}"))
    if not cases:
        return CheckResult("partials d alpha_{i-1}/d x_j, d alpha_{i-1}/d theta_hat_{v,j} vs finite differences",
                           0, 0.0, REL_TOL_PARTIALS, "", note="n = 1 has no virtual control", applicable=False)
    alphas = list(ctrl.virtual_control)
    fa, base = _numeric(ctrl, alphas)
    fd_derived, _ = _numeric(ctrl, [c[2] for c in cases])
    index = {b: k for k, b in enumerate(base)}
    sampler = _Sampler(ctrl, seed)
    acc = _Worst()
    for _ in range(points):
        pt = sampler.point()
        v = np.array([pt[b] for b in base])
        derived = np.array(fd_derived(v)).ravel()
        alpha_at_v = np.array(fa(v)).ravel()
        for (k_alpha, var, _e, label), d in zip(cases, derived):
            k = index[var]
            h = 1e-3 * max(1.0, abs(v[k]))

            def central(step):
                vp, vm = v.copy(), v.copy()
                vp[k] += step
                vm[k] -= step
                return (float(fa(vp)[k_alpha - 1]) - float(fa(vm)[k_alpha - 1])) / (2 * step)

            # Richardson extrapolation of the central difference to O(h^6): the truncation error
            # stays orders below the tolerance even for the high derivatives of a 6th-order chain
            d1, d2, d4 = central(h), central(h / 2), central(h / 4)
            r1, r2 = (4 * d2 - d1) / 3, (4 * d4 - d2) / 3
            fd = (16 * r2 - r1) / 15
            scale = 1e-6 * max(1.0, abs(alpha_at_v[k_alpha - 1]))
            acc.add(_rel(fd - d, d, scale), lambda: f"{label} (derived {d:.12g}, finite difference {fd:.12g})")
    return acc.result("partials d alpha_{i-1}/d x_j, d alpha_{i-1}/d theta_hat_{v,j} vs finite differences",
                      REL_TOL_PARTIALS)


class _MpEvaluator:
    """Evaluate sympy expressions over the DAG in high-precision arithmetic."""

    MODULES = [{"SmoothSign": SmoothSign.mp,
                "Heaviside": lambda s, h0=1: mpmath.mpf(1) if s >= 0 else mpmath.mpf(0),
                "sign": mpmath.sign,
                **{f.sympy.__name__: f.mp for f in SPEC_FUNCTIONS.values()}}, "mpmath"]

    def __init__(self, ctrl: Controller, exprs: list[sp.Expr], digits: int = 40):
        self.digits = digits
        self.steps = []
        for s in ctrl.dag.needed(exprs):
            self.steps.append(self._compile(s, ctrl.dag.defs[s]))
        self.outs = [self._compile(None, e) for e in exprs]

    def _compile(self, target, expr):
        args = sorted(expr.free_symbols, key=sp.default_sort_key)
        return target, args, sp.lambdify(args, expr, modules=self.MODULES)

    def __call__(self, pt: dict[sp.Symbol, float]) -> list:
        with mpmath.workdps(self.digits):
            env = {k: mpmath.mpf(v) for k, v in pt.items()}
            for target, args, f in self.steps:
                env[target] = f(*[env[a] for a in args])
            return [f(*[env[a] for a in args]) for _t, args, f in self.outs]


def _condition_scales(f) -> ca.Function:
    """sum_j |v_j df_k/dv_j| for every output k: the size of the terms that
    make up f_k (its componentwise condition scale)."""
    ins = f.function.sx_in()
    v = ca.vertcat(*ins)
    out = ca.vertcat(*f.function.call(ins))
    jac = ca.jacobian(out, v)
    return ca.Function("scale", ins, [ca.mtimes(ca.fabs(jac), ca.fabs(v))])


def check_c(ctrl: Controller, code: EmittedCode, points: int, seed: int) -> CheckResult:
    """Error of each output relative to max(|f|, sum_j |v_j df/dv_j|): an output
    that is a small difference of large terms is judged against those terms,
    since no evaluation in floating point can do better. The plain relative
    error is reported alongside."""
    lib = load(compile_shared(code.files, f"{code.name}.c"))
    cf = CFunctions(lib, code.name, code.functions, code.precision, code.sizes["WORK_SIZE"])
    tol = REL_TOL_C[code.precision]
    per_fn = [(f, _MpEvaluator(ctrl, list(f.spec.flat_exprs)), _condition_scales(f))
              for f in code.functions]
    sampler = _Sampler(ctrl, seed)
    acc, worst_plain = _Worst(), 0.0
    for _ in range(points):
        pt = sampler.point()
        # C receives the sample rounded to its precision; the reference uses the same values
        pt = {k: float(np.asarray(v, dtype=cf.dtype)) for k, v in pt.items()}
        for f, ev, scale_fn in per_fn:
            args = [pt[p.symbols[0]] if p.scalar else np.array([pt[s] for s in p.symbols]) for p in f.inputs]
            got = np.concatenate(cf(f.name, *args)) if f.outputs else np.zeros(0)
            ref = ev(pt)
            scales = np.array(scale_fn(*[np.atleast_1d(a) for a in args])).ravel()
            for k, (g, r) in enumerate(zip(got, ref)):
                diff = abs(mpmath.mpf(float(g)) - r)
                err = float(diff / max(abs(r), mpmath.mpf(scales[k]), mpmath.mpf(1e-300)))
                worst_plain = max(worst_plain, float(diff / max(abs(r), mpmath.mpf(1e-300))))
                acc.add(err, lambda: f"{code.name}_{f.name} output {k} (C {float(g):.17g}, "
                                     f"exact {mpmath.nstr(r, 20)})")
    return acc.result(f"emitted C ({code.precision}) vs sympy in 40-digit arithmetic", tol,
                      note=f"plain relative error {worst_plain:.1e}")


def check_identity(ctrl: Controller, points: int, seed: int) -> CheckResult:
    m = ctrl.model
    n = m.n
    u_sym = m.u
    rhs = [e.xreplace({u_sym: ctrl.u}) for e in ctrl.plant_rhs]          # closed loop D^a x
    est_syms = [s.symbol for s in m.estimates]
    theta_hat = {s for vec in m.theta_hat_v for s in vec}
    rho_hat = set(m.rho_hat)
    extended = m.chain_rule == "extended"
    phi_v_th_tilde = [((ctrl.phi_v[i].T * (m.theta_v(i) - m.theta_hat_v[i - 1]))[0]) for i in range(1, n + 1)]
    probe_exprs = (list(ctrl.z) + list(ctrl.virtual_control) + rhs + phi_v_th_tilde
                   + list(ctrl.adaptive_law) + [ctrl.robust])
    fprobe, base = _numeric(ctrl, probe_exprs)
    index = {b: k for k, b in enumerate(base)}
    # directional derivative of alpha_1..alpha_{n-1} by CasADi's forward AD: an
    # implementation independent of the sympy chain rule that derived zeta_i
    b_sym = ca.SX.sym("b", len(base))
    dirn = ca.SX.sym("v", len(base))
    alpha_sx = fprobe(b_sym)[n:2 * n - 1]
    fjvp = ca.Function("jvp", [b_sym, dirn], [ca.jtimes(alpha_sx, b_sym, dirn)])
    sampler = _Sampler(ctrl, seed)
    acc = _Worst()
    for _ in range(points):
        pt = sampler.point()
        v = np.array([pt[b] for b in base])
        vals = np.array(fprobe(v)).ravel()
        z = vals[:n]
        ofs = 2 * n - 1                      # skip z and alpha
        dx = vals[ofs:ofs + n]
        ptt = vals[ofs + n:ofs + 2 * n]
        dest = vals[ofs + 2 * n:ofs + 2 * n + len(est_syms)]
        s_n = vals[-1]
        # the paper's chain rule: alpha_{i-1} moves along D^a x and D^a theta_hat_{v,j} only;
        # the rho_hat, r and D^a r terms belong to the approximation error rho (docs/method.md#terms-left-to-rho).
        # The "extended" design also moves it along D^a rho_hat and D^a r.
        direction = np.zeros(len(base))
        for k, x in enumerate(m.x):
            direction[index[x]] = dx[k]
        for k, s in enumerate(est_syms):
            if s in theta_hat or (extended and s in rho_hat):
                direction[index[s]] = dest[k]
        if extended:
            direction[index[m.r]] = v[index[m.dr]]
        for i in range(1, n + 1):
            if i == 1:
                chain = v[index[m.dr]]
            else:
                chain = float(fjvp(v, direction)[i - 2])
            lhs = dx[i - 1] - chain
            rhs_i = (z[i] if i < n else 0.0) - (z[i - 2] if i > 1 else 0.0) - float(m.c[i - 1]) * z[i - 1] + ptt[i - 1]
            if i > 1:
                rhs_i -= v[index[m.rho_hat[i - 2]]]
            if i == n:
                rhs_i += -s_n * v[index[m.D_hat]] + v[index[m.d]]
            err = _rel(lhs - rhs_i, rhs_i, max(1.0, abs(dx[i - 1]), abs(chain)))   # vs the largest term
            acc.add(err, lambda: f"i = {i} (D^a z_i = {lhs:.12g}, identity gives {rhs_i:.12g})")
    return acc.result("design identity D^a z_i = z_{i+1} - z_{i-1} - c_i z_i + phi_v' theta_tilde - rho_hat "
                      "(docs/method.md#design-identity)",
                      REL_TOL_IDENTITY)


def verify(ctrl: Controller, code: EmittedCode, points: int = 100, seed: int = 1) -> VerifyReport:
    if points < 1 or seed < 0:
        raise FogenError(f"verify needs points >= 1 and seed >= 0, got points = {points}, seed = {seed}")
    checks = (
        check_partials(ctrl, points, seed),
        check_c(ctrl, code, points, seed + 1),
        check_identity(ctrl, points, seed + 2),
    )
    return VerifyReport(ctrl.model.name, points, checks)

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
   (plus -s(z_n) D_bar + d for i = n; D_bar = D_hat, or its clamp to [0, D_max]), and the
   Lyapunov identity of the laws (docs/method.md#lyapunov-identity):
       sum_i z_i D^a z_i - sum_i th_tilde_i' Gamma_i^{-1} D^a th_hat_i
         - sum_i (rho_bar_{i-1} - rho_hat_{i-1}) D^a rho_hat_{i-1} / lambda_{i-1} - (D - D_hat) D^a D_hat / eta
       = -sum_i c_i z_i^2 - sum_i rho_bar_{i-1} z_i + z_n d - D z_n s(z_n) + Delta,
   Delta = the terms of the deployable modifications (zero for the paper's design).
4. Sampled data (fogen.checks.sampled_check; docs/method.md#sampled-data-check): lambda*, the stability limit of the
   sampled loop at the spec's alpha and h (bisection on runs of the test equation through
   the emitted integrator and through the zero-order hold), against the gain
   (k0 + slope of the robust term at z_n = 0) h^alpha of the fast mode.

Runtime gains (docs/method.md#runtime-gains): checks 1-3 draw the gains at random at every
point (each positive gain in [default/2, 2 default], log-uniformly; Gamma_i a random
symmetric positive definite matrix of the default's scale), so the C is compared with
40-digit sympy at random gains. Check 4 holds at the default gains only (set_gains does not
re-check it). 5. Runtime vs constant: the runtime-gain C at the default gains against the
constant-gain C of the same design, every output, relative to its condition scale.
"""

from __future__ import annotations

import math

import casadi as ca
import mpmath
import numpy as np
import sympy as sp

from fogen.checks.closed_loop import check_closed_loop
from fogen.checks.results import CheckResult, VerifyReport
from fogen.checks.sampled_check import check_sampled
from fogen.codegen.numeric import casadi_function
from fogen.core.functions import SPEC_FUNCTIONS
from fogen.design.vocabulary import SmoothSign
from fogen.design.derive import Derivation
from fogen.design.modifications import BoundaryLayer, DeadZone, Leakage, Projection
from fogen.codegen.binding import open_library
from fogen.codegen.emit import EmittedCode
from fogen.core.errors import FogenError

REL_TOL_PARTIALS = 1e-6
REL_TOL_C = {"double": 1e-12, "float": 1e-4}
REL_TOL_IDENTITY = 1e-9
# runtime-gain C at the default gains vs the constant-gain C: the two differ only in how the
# gains enter the rounding (sympy folds the constant design's rationals before CasADi sees them)
REL_TOL_RUNTIME = {"double": 1e-15, "float": 1e-6}
GAIN_SPREAD = 2.0               # random gains: default / GAIN_SPREAD .. default * GAIN_SPREAD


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
    """Random points in the space of controller inputs and plant parameters (and, with
    runtime gains, of the gains: `random_gains`; else the defaults)."""

    def __init__(self, ctrl: Derivation, seed: int, random_gains: bool = True):
        self.m = ctrl.model
        self.rng = np.random.default_rng(seed)
        self.random_gains = random_gains

    def gains(self) -> dict[sp.Symbol, float]:
        """Positive gains log-uniform in [default / GAIN_SPREAD, default GAIN_SPREAD]; Gamma_i =
        s (A A'/q + I/2), A standard normal, s the mean of the default's diagonal."""
        m, rng = self.m, self.rng
        out = {g.symbol: float(g.default) for g in m.gains}
        if not self.random_gains:
            return out
        spread = math.log(GAIN_SPREAD)
        for g in m.gains:
            if g.rule == "positive":
                out[g.symbol] = float(g.default) * math.exp(rng.uniform(-spread, spread))
        for G in m.Gamma:
            q = G.rows
            scale = float(np.mean([float(m.numeric(G[k, k])) for k in range(q)]))
            A = rng.standard_normal((q, q))
            S = scale * (A @ A.T / q + 0.5 * np.eye(q))
            for j in range(q):
                for k in range(j, q):
                    out[G[j, k]] = float(S[j, k])
        return out

    def point(self) -> dict[sp.Symbol, float]:
        """x, r and the estimates inside the model's operating region (the spec's `region`,
        docs/method.md#operating-region); D_hat with a projection on both sides of both ends
        of [0, D_max] (the projection's switch is part of what is checked)."""
        m, rng = self.m, self.rng
        region = m.region
        pt = {m.t: rng.uniform(0.0, 3.0), m.r: rng.uniform(*region.r), m.dr: rng.uniform(-1, 1),
              m.d: rng.uniform(-1, 1), m.u: rng.uniform(-1, 1)}
        pt.update({x: rng.uniform(*box) for x, box in zip(m.x, region.x)})
        pt.update({s.symbol: rng.uniform(*box) for s, box in zip(m.estimates, region.est)})
        gains = self.gains() if m.gains else {}
        pt.update(gains)
        if m.D_max is not None:    # both sides of both ends of the projection's range [0, D_max]
            pt[m.D_hat] = rng.uniform(-0.25, 1.25) * _value(m.D_max, gains)
        pt.update({s.symbol: rng.uniform(0.5, 1.5) for s in m.theta_slots})
        return pt


def _value(expr, gains: dict) -> float:
    """A design value as a float: a number, or a runtime gain's symbol at the point's gains."""
    return float(sp.sympify(expr).xreplace(gains)) if gains else float(expr)


_NON_SMOOTH = (sp.Abs, sp.sign, sp.Heaviside, sp.Max, sp.Min)


def _switches(ctrl: Derivation, exprs: list[sp.Expr]) -> list[sp.Expr]:
    """The switching functions of the non-smooth pieces `exprs` contain (the e-modification's
    |z_i|, ...): the argument of Abs, sign and U; every pairwise difference of the arguments of
    Max and Min. The expressions are smooth wherever none of these changes sign."""
    out: list[sp.Expr] = []
    for sym in ctrl.dag.needed(exprs):
        for f in sorted(ctrl.dag.defs[sym].atoms(*_NON_SMOOTH), key=sp.default_sort_key):
            if isinstance(f, (sp.Max, sp.Min)):
                out += [a - b for k, a in enumerate(f.args) for b in f.args[k + 1:]]
            else:
                out.append(f.args[0])
    return out


def check_partials(ctrl: Derivation, points: int, seed: int) -> CheckResult:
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
    fa, base = casadi_function(ctrl, alphas)
    fd_derived, _ = casadi_function(ctrl, [c[2] for c in cases])
    switches = _switches(ctrl, alphas)
    fsw = casadi_function(ctrl, switches)[0] if switches else None
    index = {b: k for k, b in enumerate(base)}
    sampler = _Sampler(ctrl, seed)
    acc = _Worst()
    skipped = 0
    for _ in range(points):
        pt = sampler.point()
        v = np.array([pt[b] for b in base])
        derived = np.array(fd_derived(v)).ravel()
        alpha_at_v = np.array(fa(v)).ravel()
        side = np.sign(np.array(fsw(v)).ravel()) if fsw is not None else None
        for (k_alpha, var, _e, label), d in zip(cases, derived):
            k = index[var]
            h = 1e-3 * max(1.0, abs(v[k]))
            if fsw is not None and _crosses(fsw, v, k, h, side):
                skipped += 1      # a kink inside the stencil: no finite difference there
                continue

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
    note = f"{skipped} skipped: a kink of |.|, max or min within the stencil" if skipped else ""
    return acc.result("partials d alpha_{i-1}/d x_j, d alpha_{i-1}/d theta_hat_{v,j} vs finite differences",
                      REL_TOL_PARTIALS, note)


def _crosses(fsw: ca.Function, v: np.ndarray, k: int, h: float, side: np.ndarray) -> bool:
    """True when a switching function changes sign between v and v +- h e_k (the widest
    points of the central-difference stencil)."""
    for step in (h, -h):
        w = v.copy()
        w[k] += step
        if np.any(np.sign(np.array(fsw(w)).ravel()) != side):
            return True
    return False


class _MpEvaluator:
    """Evaluate sympy expressions over the DAG in high-precision arithmetic."""

    MODULES = [{"SmoothSign": SmoothSign.mp,
                "Heaviside": lambda s, h0=1: mpmath.mpf(1) if s >= 0 else mpmath.mpf(0),
                "sign": mpmath.sign,
                **{f.sympy.__name__: f.mp for f in SPEC_FUNCTIONS.values()}}, "mpmath"]

    def __init__(self, ctrl: Derivation, exprs: list[sp.Expr], digits: int = 40):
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
            return [mpmath.mpf(f(*[env[a] for a in args])) for _t, args, f in self.outs]


def _condition_scales(f) -> ca.Function:
    """sum_j |v_j df_k/dv_j| for every output k: the size of the terms that
    make up f_k (its componentwise condition scale)."""
    ins = f.function.sx_in()
    v = ca.vertcat(*ins)
    out = ca.vertcat(*f.function.call(ins))
    jac = ca.jacobian(out, v)
    return ca.Function("scale", ins, [ca.mtimes(ca.fabs(jac), ca.fabs(v))])


def check_c(ctrl: Derivation, code: EmittedCode, points: int, seed: int) -> CheckResult:
    """Error of each output relative to max(|f|, sum_j |v_j df/dv_j|): an output
    that is a small difference of large terms is judged against those terms,
    since no evaluation in floating point can do better. The plain relative
    error is reported alongside."""
    cf = open_library(code)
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
            got = np.concatenate(cf.evaluate(f.name, *args)) if f.outputs else np.zeros(0)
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


def robust_value(robust: str, z: float, eps: float) -> float:
    """s(z) of the robust term in use, in floating point (independent of the derivation)."""
    if robust == "sg":
        return z / math.hypot(z, eps) if z != 0.0 else 0.0
    if robust == "sign":
        return float(np.sign(z))
    return math.atan(10.0 * z)


class _Modifications:
    """The deployable modifications as the check computes them from the model's parameters,
    independently of the derivation (docs/method.md#deployable-modifications); gains: the
    values of the runtime gains at the point (empty: constant gains)."""

    def __init__(self, m, gains: dict | None = None):
        gains = gains or {}
        self.m = m
        self.a = _value(m.a, gains)
        self.eps_min = _value(m.eps_min, gains)
        self.D_max = None if m.D_max is None else _value(m.D_max, gains)
        self.sigma = tuple(_value(s, gains) for s in (m.sigma_theta, m.sigma_rho, m.sigma_D))
        self.dead_zone = None if m.dead_zone_width is None else _value(m.dead_zone_width, gains)

    def eps(self, t: float, D_hat: float) -> float:
        return BoundaryLayer.epsilon_value(self.m.boundary_layer, self.a, self.eps_min, self.D_max, t,
                                           self.D_bar(D_hat))

    def D_bar(self, D_hat: float) -> float:
        return Projection.clamped_value(self.D_max, D_hat)

    def drive(self, z_n: float, eps: float) -> float:
        """e_n: z_n, or z_Delta = z_n - sat_w(z_n) with the dead zone (w = eps, or its own width)."""
        return DeadZone.error_value(self.m.dead_zone, self.dead_zone, z_n, eps)

    def weight(self, z_i: float) -> float:
        return Leakage.weight_value(self.m.leakage_kind, z_i)

    def projected(self, f: float, D_hat: float) -> float:
        return Projection.law_value(self.D_max, D_hat, f)


def check_identity(ctrl: Derivation, points: int, seed: int) -> CheckResult:
    """The design identity of D^a z_i (with D_bar where u uses the projected D_hat) and the
    Lyapunov identity of the laws, both against values the check computes itself from the
    model's parameters (docs/method.md#design-identity, docs/method.md#lyapunov-identity)."""
    m = ctrl.model
    n = m.n
    u_sym = m.u
    rhs = [e.xreplace({u_sym: ctrl.u}) for e in ctrl.plant_rhs]          # closed loop D^a x
    est_syms = [s.symbol for s in m.estimates]
    theta_hat = {s for vec in m.theta_hat_v for s in vec}
    rho_hat = set(m.rho_hat)
    extended = m.chain_rule == "extended"
    phi_v_th_tilde = [((ctrl.phi_v[i].T * (m.theta_v(i) - m.theta_hat_v[i - 1]))[0]) for i in range(1, n + 1)]
    # the actuator's deficit g (sat(v) - v): what clip leaves in D^a z_n (docs/method.md#actuator-limits)
    deficit = m.g * (ctrl.u - ctrl.u_free) if m.saturation == "clip" else sp.Integer(0)
    probe_exprs = (list(ctrl.z) + list(ctrl.virtual_control) + rhs + phi_v_th_tilde
                   + list(ctrl.adaptive_law) + list(ctrl.phi_v[n]) + [deficit])
    fprobe, base = casadi_function(ctrl, probe_exprs)
    index = {b: k for k, b in enumerate(base)}
    # directional derivative of alpha_1..alpha_{n-1} by CasADi's forward AD: an
    # implementation independent of the sympy chain rule that derived zeta_i
    b_sym = ca.SX.sym("b", len(base))
    dirn = ca.SX.sym("v", len(base))
    alpha_sx = fprobe(b_sym)[n:2 * n - 1]
    fjvp = ca.Function("jvp", [b_sym, dirn], [ca.jtimes(alpha_sx, b_sym, dirn)])
    # est layout: theta_hat_{v,1..n}, rho_hat_1..n-1, D_hat
    offsets = np.cumsum([0, *m.q])
    i_D = est_syms.index(m.D_hat)
    i_chi = est_syms.index(m.chi) if m.chi is not None else None
    sampler = _Sampler(ctrl, seed)
    bounds = np.random.default_rng(seed + 1000)     # the true rho_bar and D of the Lyapunov function
    acc = _Worst()
    for _ in range(points):
        pt = sampler.point()
        gains = {g.symbol: pt[g.symbol] for g in m.gains}     # runtime gains: this point's
        mods = _Modifications(m, gains)
        gamma_inv = [np.linalg.inv(np.array([[_value(e, gains) for e in row] for row in G.tolist()]))
                     for G in m.Gamma]
        lam = [_value(v, gains) for v in m.lam]
        c = [_value(v, gains) for v in m.c]
        eta = _value(m.eta, gains)
        v = np.array([pt[b] for b in base])
        vals = np.array(fprobe(v)).ravel()
        z = vals[:n]
        ofs = 2 * n - 1                      # skip z and alpha
        dx = vals[ofs:ofs + n]
        ptt = vals[ofs + n:ofs + 2 * n]
        dest = vals[ofs + 2 * n:ofs + 2 * n + len(est_syms)]
        phi_vn = vals[ofs + 2 * n + len(est_syms):-1]
        du = vals[-1]
        D_hat = v[index[m.D_hat]]
        d = v[index[m.d]]
        eps = mods.eps(v[index[m.t]], D_hat)
        # anti-windup (docs/method.md#actuator-limits): step n works on zbar_n = z_n - chi
        chi = v[index[m.chi]] if m.chi is not None else 0.0
        zn = z[n - 1] - chi
        s_n = robust_value(m.robust, zn, eps)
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
        lhs_z = []
        for i in range(1, n + 1):
            if i == 1:
                chain = v[index[m.dr]]
            else:
                chain = float(fjvp(v, direction)[i - 2])
            lhs = dx[i - 1] - chain - (dest[i_chi] if i == n and m.chi is not None else 0.0)
            lhs_z.append(lhs)
            z_i = zn if i == n else z[i - 1]
            rhs_i = (z[i] if i < n else 0.0) - (z[i - 2] if i > 1 else 0.0) - c[i - 1] * z_i + ptt[i - 1]
            if i > 1:
                rhs_i -= v[index[m.rho_hat[i - 2]]]
            if i == n:
                rhs_i += -s_n * mods.D_bar(D_hat) + d + du
            err = _rel(lhs - rhs_i, rhs_i, max(1.0, abs(dx[i - 1]), abs(chain)))   # vs the largest term
            acc.add(err, lambda: f"i = {i} (D^a z_i = {lhs:.12g}, identity gives {rhs_i:.12g})")
        # Lyapunov identity (docs/method.md#lyapunov-identity)
        rho_bar = bounds.uniform(0.5, 1.5, n - 1)
        D_true = bounds.uniform(0.5, 1.5)
        est = np.array([pt[s] for s in est_syms])
        z_eff = [*z[:n - 1], zn]                   # the errors whose squares V sums
        terms_lhs = [z_eff[i] * lhs_z[i] for i in range(n)]
        th_tilde = []
        for i in range(1, n + 1):
            lo, hi = offsets[i - 1], offsets[i]
            tt = np.array([pt[s] for s in m.theta_v(i)]) - est[lo:hi]
            th_tilde.append(tt)
            terms_lhs.append(-tt @ gamma_inv[i - 1] @ dest[lo:hi])
        r0 = offsets[n]
        for i in range(2, n + 1):
            terms_lhs.append(-(rho_bar[i - 2] - est[r0 + i - 2]) * dest[r0 + i - 2] / lam[i - 2])
        terms_lhs.append(-(D_true - D_hat) * dest[i_D] / eta)
        e_n = mods.drive(zn, eps)
        s_th, s_rho, s_D = mods.sigma
        w = [mods.weight(zi) for zi in z]
        f_free = eta * (e_n * s_n - s_D * w[n - 1] * D_hat)
        terms_rhs = [-c[i] * z_eff[i] ** 2 for i in range(n)]
        terms_rhs += [-rho_bar[i - 2] * z_eff[i - 1] for i in range(2, n + 1)]
        terms_rhs += [zn * d, zn * du, -D_true * zn * s_n,
                      zn * s_n * (D_hat - mods.D_bar(D_hat)),                              # clamp in u
                      (D_true - D_hat) * (f_free - mods.projected(f_free, D_hat)) / eta]     # projection
        dead = th_tilde[n - 1] @ phi_vn + (D_true - D_hat) * s_n
        if n > 1:
            dead += rho_bar[n - 2] - est[r0 + n - 2]
        terms_rhs.append(-(e_n - zn) * dead)                                                 # dead zone
        if n > 1:
            terms_rhs.append(z[n - 2] * chi)              # z_{n-1} z_n - z_{n-1} zbar_n: the auxiliary coupling
        terms_rhs += [s_th * w[i - 1] * th_tilde[i - 1] @ est[offsets[i - 1]:offsets[i]]
                      for i in range(1, n + 1)]                                              # leakage
        terms_rhs += [s_rho * w[i - 1] * (rho_bar[i - 2] - est[r0 + i - 2]) * est[r0 + i - 2]
                      for i in range(2, n + 1)]
        terms_rhs.append(s_D * w[n - 1] * (D_true - D_hat) * D_hat)
        W, W_ref = math.fsum(terms_lhs), math.fsum(terms_rhs)
        scale = max(1.0, *(abs(t) for t in terms_lhs + terms_rhs))
        acc.add(_rel(W - W_ref, W_ref, scale), lambda: f"Lyapunov identity (W = {W:.12g}, identity gives {W_ref:.12g})")
    return acc.result("design identity D^a z_i = z_{i+1} - z_{i-1} - c_i z_i + phi_v' theta_tilde - rho_hat "
                      "and the Lyapunov identity of the laws (docs/method.md#design-identity)",
                      REL_TOL_IDENTITY)


def check_runtime(ctrl: Derivation, code: EmittedCode, points: int, seed: int) -> CheckResult:
    """The runtime-gain C at the default gains against the constant-gain C of the same design
    (model.constant(): every gain replaced by its default), every output of every expression
    function at random points, the error relative to max(|f|, sum_j |v_j df/dv_j|) as in
    check_c; the note counts the outputs that are bitwise equal."""
    from fogen.codegen.pipeline import Build, BuildOptions

    history = code.manifest.history if code.manifest else None
    const = Build.of_model(ctrl.model.constant(), BuildOptions(code.precision, history)).code
    run_c, const_c = open_library(code), open_library(const)
    scales = {f.name: _condition_scales(f) for f in const.functions}
    sampler = _Sampler(ctrl, seed, random_gains=False)
    acc, equal, total = _Worst(), 0, 0
    for _ in range(points):
        pt = {k: float(np.asarray(v, dtype=run_c.dtype)) for k, v in sampler.point().items()}
        for f, fc in zip(code.functions, const.functions):
            def args(fn):
                return [pt[p.symbols[0]] if p.scalar else np.array([pt[s] for s in p.symbols]) for p in fn.inputs]
            got = np.concatenate(run_c.evaluate(f.name, *args(f)))
            ref = np.concatenate(const_c.evaluate(fc.name, *args(fc)))
            scale = np.array(scales[fc.name](*[np.atleast_1d(a) for a in args(fc)])).ravel()
            for k, (g, r) in enumerate(zip(got, ref)):
                total += 1
                equal += int(g == r or (np.isnan(g) and np.isnan(r)))
                err = abs(float(g) - float(r)) / max(abs(float(r)), float(scale[k]), 1e-300)
                acc.add(err, lambda: f"{code.name}_{f.name} output {k} (runtime {float(g):.17g}, "
                                     f"constant {float(r):.17g})")
    return acc.result(f"runtime-gain C at the default gains vs the constant-gain C ({code.precision})",
                      REL_TOL_RUNTIME[code.precision], note=f"{equal} of {total} outputs bitwise equal")


def verify(ctrl: Derivation, code: EmittedCode, points: int = 100, seed: int = 1, build=None) -> VerifyReport:
    """The checks of `fogen verify`; with `build` (the fogen.codegen.pipeline.Build of ctrl and
    code) also the spec's own closed-loop run (fogen.checks.closed_loop)."""
    if points < 1 or seed < 0:
        raise FogenError(f"verify needs points >= 1 and seed >= 0, got points = {points}, seed = {seed}")
    checks = (
        check_partials(ctrl, points, seed),
        check_c(ctrl, code, points, seed + 1),
        check_identity(ctrl, points, seed + 2),
        check_sampled(ctrl),
        *((check_runtime(ctrl, code, points, seed + 3),) if ctrl.model.runtime_gains else ()),
        *((check_closed_loop(build),) if build is not None else ()),
    )
    return VerifyReport(ctrl.model.name, points, checks)

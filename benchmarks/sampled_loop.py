"""The sampled (ZOH) closed loop, in C, for the study of docs/sampled_design.md.

    plant      D^a x = f(x, u_k, d(t)) on [kh, (k+1)h), integrated by the fixed-memory
               PECE on h/M (its own tables), u_k held (zero-order hold);
    controller at t = kh only, exactly the firmware's `<name>_step` sequence
               (correct the estimates' prediction with the new x_k, u_k and the laws
               from the corrected estimates, commit, predict), calling the emitted
               `<name>_control_law` and `<name>_errors`, with the modifications below.

Modifications (all run-time parameters, the emitted C is the paper's design):
    eps(t) = max(e^{-a t}, eps_inf, kappa h^a D_used)    boundary layer (the control law gets
               t_eff = -ln(eps)/a_spec, which it only uses in eps = exp(-a_spec t); so a may
               also differ from the spec's)
    D_max, d_mode: 0 none; 1 clamp the D_hat used in u (and in the laws) to [0, D_max];
               2 = 1 + projection of the D law (0 when D_hat >= D_max and law > 0, or
               D_hat <= 0 and law < 0); 3 = 1 + clamp of the stored state through its
               history: the committed law value is replaced by (D_max - C)/c_0 (or -C/c_0)
               whenever C + c_0 f leaves [0, D_max] (C, c_0: known part and implicit weight)
    leakage    law_j -= g_j sigma_j w est_j, w = 1 (sigma-modification) or |z_n| (e-modification),
               sigma per group (theta_hat, rho_hat, D_hat), g_j the adaptation gain of est_j
               (diagonal of Gamma_i, lambda_i, eta): D^a theta_hat = Gamma (phi z - sigma w theta_hat)
    dead_zone  the z_n-driven laws (theta_hat_{v,n}, rho_hat_{n-1}, D_hat) use
               z_Delta = z_n - eps sat(z_n/eps) in place of z_n
The sample node of the plant stores f at the mean of old and new u (a < 1) or at the
new u (a = 1): the ZOH limit of this plant integration is within 0.03 % of the exact
one at M = 10 (fogen.fractional.stability.zoh_stability_limit, jump="auto").

Metrics are accumulated in C over the window t >= t_window: TV(u), max |z1|, rms z1,
max |z_n|, sup |u|; over the whole run: sup |u|, sup/final D_hat used and stored,
sup |estimate|, sup |x|, the time of divergence (|x| > bound or not finite).
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import math
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fogen.codegen.emit import emit  # noqa: E402
from fogen.core.symbols import TIME  # noqa: E402
from fogen.design.derive import derive  # noqa: E402
from fogen.design.model import build_model  # noqa: E402
from fogen.fractional.c_render import double_literal, render_integrator  # noqa: E402
from fogen.fractional.caputo import reference_signal, signal_function  # noqa: E402
from fogen.fractional.fixed_memory import design_scheme  # noqa: E402
from fogen.frontend.spec import load_spec  # noqa: E402
from fogen.toolchain.cbuild import compile_shared, load  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NPAR = 16
NMET = 20
MET = ("tv", "z1_max", "z1_sq", "count", "u_sup", "u_sup_window", "D_used_sup", "D_stored_sup",
       "D_used_final", "D_stored_final", "diverged_at", "est_sup", "u_prev", "zn_max", "x_sup",
       "theta_sup", "rho_sup", "eps_final", "gain_sup", "reserved")

_DRIVER = r"""
#include <math.h>
#include <stddef.h>
#include "@P@.c"

@PLANT_H@
@PLANT_C@

#define SL_NX @U@_NX
#define SL_NEST @U@_NEST
#define SL_NTH @U@_NTHETA
#define SL_THN_LO @THN_LO@
#define SL_THN_HI @THN_HI@
#define SL_RHO_LO @RHO_LO@
#define SL_D @D_IDX@
#define SL_NPAR @NPAR@
#define SL_NMET @NMET@
#define SL_LOGW (7 + SL_NX + SL_NEST)

typedef struct {
    @P@_ctrl_fi_state cfi;
    @P@_pl_fi_state pfi;
    double x[SL_NX], est[SL_NEST], est_pred[SL_NEST], theta[SL_NTH];
    double par[SL_NPAR], met[SL_NMET], work[@U@_WORK_SIZE], gain[SL_NEST];
    double u, h, ha;
    long k;
    int stopped;
} sl_state;

size_t sl_size(void);
int sl_init(sl_state *s, const double *x0, const double *est0, const double *theta, const double *par,
            const double *gain, double h, double r0, double dr0);
long sl_run(sl_state *s, long n, const double *r, const double *dr, double *log, long stride);
void sl_metrics(const sl_state *s, double *out);

size_t sl_size(void) { return sizeof(sl_state); }

static double sl_dist(double t) { return @DIST@; }

static double sl_clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* the D_hat the control uses */
static double sl_used(const sl_state *s, double D) {
    const double Dmax = s->par[2];
    return (Dmax > 0.0 && s->par[3] >= 1.0) ? sl_clamp(D, 0.0, Dmax) : D;
}

static double sl_eps(const sl_state *s, double t, double Du) {
    double e = exp(-s->par[12] * t);
    const double ek = s->par[1] * s->ha * Du;
    if (e < s->par[0]) e = s->par[0];
    if (e < ek) e = ek;
    return e;
}

/* u and the (modified) laws at (t, x, est); z1, zn, eps, D_used out */
static void sl_law(sl_state *s, double t, const double *x, double r, double dr, const double *est,
                   double *u, double *f, double *z1, double *zn, double *eps_out, double *Du_out) {
    double eu[SL_NEST], z[SL_NX], al[SL_NX];
    double eps, teff, w, zd;
    int j;
    for (j = 0; j < SL_NEST; ++j) eu[j] = est[j];
    eu[SL_D] = sl_used(s, est[SL_D]);
    eps = sl_eps(s, t, eu[SL_D]);
    teff = (eps > 0.0) ? -log(eps) / s->par[9] : t;
    @P@_control_law(teff, x, r, dr, eu, u, f, s->work);
    @P@_errors(x, r, dr, eu, z, al, s->work);
    *z1 = z[0];
    *zn = z[SL_NX - 1];
    if (s->par[8] != 0.0) {          /* dead zone on the z_n-driven laws */
        const double q = *zn;
        zd = (q > eps) ? q - eps : ((q < -eps) ? q + eps : 0.0);
        w = (q != 0.0) ? zd / q : 0.0;
        for (j = SL_THN_LO; j < SL_THN_HI; ++j) f[j] *= w;
        if (SL_RHO_LO >= 0) f[SL_NEST - 2] *= w;
        f[SL_D] *= w;
    }
    w = (s->par[7] != 0.0) ? fabs(*zn) : 1.0;     /* leakage: sigma or e-modification */
    for (j = 0; j < SL_NEST; ++j) {
        const double sig = (j == SL_D) ? s->par[6] : ((SL_RHO_LO >= 0 && j >= SL_RHO_LO) ? s->par[5] : s->par[4]);
        f[j] -= s->gain[j] * sig * w * est[j];
    }
    if (s->par[3] == 2.0) {          /* projection of the D law */
        if ((est[SL_D] >= s->par[2] && f[SL_D] > 0.0) || (est[SL_D] <= 0.0 && f[SL_D] < 0.0)) f[SL_D] = 0.0;
    }
    *eps_out = eps;
    *Du_out = eu[SL_D];
}

static void sl_plant_rhs(const sl_state *s, double t, const double *x, double u, double *F) {
    double work[@U@_WORK_SIZE];
    @P@_plant_rhs(t, x, u, s->theta, sl_dist(t), F, work);
}

int sl_init(sl_state *s, const double *x0, const double *est0, const double *theta, const double *par,
            const double *gain, double h, double r0, double dr0) {
    double f[SL_NEST], F[SL_NX], z1, zn, eps, Du;
    int j;
    for (j = 0; j < SL_NX; ++j) s->x[j] = x0[j];
    for (j = 0; j < SL_NEST; ++j) s->est[j] = est0[j];
    for (j = 0; j < SL_NTH; ++j) s->theta[j] = theta[j];
    for (j = 0; j < SL_NPAR; ++j) s->par[j] = par[j];
    for (j = 0; j < SL_NEST; ++j) s->gain[j] = gain[j];
    for (j = 0; j < SL_NMET; ++j) s->met[j] = 0.0;
    s->met[10] = -1.0;
    s->h = h;
    s->ha = pow(h, @ALPHA@);
    s->k = 0;
    s->stopped = 0;
    sl_law(s, 0.0, s->x, r0, dr0, s->est, &s->u, f, &z1, &zn, &eps, &Du);
    @P@_ctrl_fi_init(&s->cfi, s->est, f, 0);
    @P@_ctrl_fi_predict(&s->cfi, s->est_pred);
    sl_plant_rhs(s, 0.0, s->x, s->u, F);
    @P@_pl_fi_init(&s->pfi, s->x, F, 1);
    s->met[12] = s->u;
    return isfinite(s->u) ? 0 : 1;
}

/* the estimates' PECE step at sample k with the measured x: est, f, u */
static void sl_controller(sl_state *s, double t, double r, double dr, double *z1, double *zn,
                          double *eps, double *Du) {
    double fp[SL_NEST], f[SL_NEST], est[SL_NEST], zero[SL_NEST], C[SL_NEST], one[SL_NEST], y1[SL_NEST];
    double u, c0, Dmax = s->par[2];
    int j;
    sl_law(s, t, s->x, r, dr, s->est_pred, &u, fp, z1, zn, eps, Du);
    @P@_ctrl_fi_correct(&s->cfi, fp, est);
    if (s->par[3] == 3.0) {
        for (j = 0; j < SL_NEST; ++j) { zero[j] = 0.0; one[j] = 1.0; }
        @P@_ctrl_fi_correct(&s->cfi, zero, C);
        @P@_ctrl_fi_correct(&s->cfi, one, y1);
        c0 = y1[SL_D] - C[SL_D];
        est[SL_D] = sl_clamp(est[SL_D], 0.0, Dmax);
        sl_law(s, t, s->x, r, dr, est, &u, f, z1, zn, eps, Du);
        if (C[SL_D] + c0 * f[SL_D] > Dmax) f[SL_D] = (Dmax - C[SL_D]) / c0;
        if (C[SL_D] + c0 * f[SL_D] < 0.0) f[SL_D] = -C[SL_D] / c0;
    } else {
        sl_law(s, t, s->x, r, dr, est, &u, f, z1, zn, eps, Du);
    }
    @P@_ctrl_fi_commit(&s->cfi, est, f);
    for (j = 0; j < SL_NEST; ++j) s->est[j] = est[j];
    @P@_ctrl_fi_predict(&s->cfi, s->est_pred);
    s->u = u;
}

long sl_run(sl_state *s, long n, const double *r, const double *dr, double *log, long stride) {
    long i;
    int j;
    const double hs = s->h / @M@.0;
    for (i = 0; i < n; ++i) {
        double xp[SL_NX], F[SL_NX], Fm[SL_NX], xc[SL_NX], z1, zn, eps, Du, tn, uold, g;
        const double t_next = (double)(s->k + 1) * s->h;
        double *m = s->met;
        if (s->stopped) return i;
        for (;;) {                                   /* plant substeps inside the period */
            tn = @P@_pl_fi_next_time(&s->pfi);
            @P@_pl_fi_predict(&s->pfi, xp);
            sl_plant_rhs(s, tn, xp, s->u, F);
            @P@_pl_fi_correct(&s->pfi, F, xc);
            sl_plant_rhs(s, tn, xc, s->u, Fm);
            if (tn >= t_next - 0.5 * hs) break;
            @P@_pl_fi_commit(&s->pfi, xc, Fm);
        }
        for (j = 0; j < SL_NX; ++j) s->x[j] = xc[j];
        s->k += 1;
        uold = s->u;
        sl_controller(s, t_next, r[i], dr[i], &z1, &zn, &eps, &Du);
        sl_plant_rhs(s, tn, xc, s->u, F);            /* the sample node: f of the new u */
        for (j = 0; j < SL_NX; ++j) F[j] = @JUMP@;
        @P@_pl_fi_commit(&s->pfi, xc, F);
        /* metrics */
        if (fabs(s->u) > m[4]) m[4] = fabs(s->u);
        if (Du > m[6]) m[6] = Du;
        if (s->est[SL_D] > m[7]) m[7] = s->est[SL_D];
        m[8] = Du;
        m[9] = s->est[SL_D];
        for (j = 0; j < SL_NEST; ++j) {
            const double a = fabs(s->est[j]);
            if (a > m[11]) m[11] = a;
            if (j < SL_THN_HI && a > m[15]) m[15] = a;
            if (SL_RHO_LO >= 0 && j >= SL_RHO_LO && j < SL_D && a > m[16]) m[16] = a;
        }
        m[17] = eps;
        g = Du / eps;
        if (g > m[18]) m[18] = g;
        if (t_next >= s->par[10] - 0.5 * s->h) {
            if (m[3] > 0.0) m[0] += fabs(s->u - uold);
            if (fabs(z1) > m[1]) m[1] = fabs(z1);
            m[2] += z1 * z1;
            m[3] += 1.0;
            if (fabs(s->u) > m[5]) m[5] = fabs(s->u);
            if (fabs(zn) > m[13]) m[13] = fabs(zn);
        }
        m[12] = s->u;
        for (j = 0; j < SL_NX; ++j) {
            if (fabs(s->x[j]) > m[14]) m[14] = fabs(s->x[j]);
            if (!(fabs(s->x[j]) <= s->par[11])) s->stopped = 1;
        }
        if (!isfinite(s->u) || !isfinite(s->est[SL_D])) s->stopped = 1;
        if (s->stopped) m[10] = t_next;
        if (log != 0 && stride > 0 && (s->k % stride) == 0) {
            double *row = log + (i / stride) * SL_LOGW;
            row[0] = t_next; row[1] = s->u; row[2] = z1; row[3] = zn; row[4] = s->est[SL_D];
            row[5] = Du; row[6] = eps;
            for (j = 0; j < SL_NX; ++j) row[7 + j] = s->x[j];
            for (j = 0; j < SL_NEST; ++j) row[7 + SL_NX + j] = s->est[j];
        }
    }
    return n;
}

void sl_metrics(const sl_state *s, double *out) {
    int j;
    for (j = 0; j < SL_NMET; ++j) out[j] = s->met[j];
}
"""


@dataclass(frozen=True)
class Modification:
    """Run-time design modifications (see the module docstring)."""
    eps_inf: float = 0.0
    kappa: float = 0.0
    D_max: float = 0.0
    d_mode: int = 0                 # 0 none, 1 clamp used value, 2 projection, 3 state clamp
    sigma_theta: float = 0.0
    sigma_rho: float = 0.0
    sigma_D: float = 0.0
    e_mod: bool = False
    dead_zone: bool = False
    decay: float | None = None      # a of e^{-a t} (default: the spec's)

    def par(self, spec_decay: float, t_window: float, bound: float) -> np.ndarray:
        p = np.zeros(NPAR)
        p[:13] = [self.eps_inf, self.kappa, self.D_max, self.d_mode, self.sigma_theta, self.sigma_rho,
                  self.sigma_D, 1.0 if self.e_mod else 0.0, 1.0 if self.dead_zone else 0.0, spec_decay,
                  t_window, bound, spec_decay if self.decay is None else self.decay]
        return p


def _cache_dir() -> Path:
    d = Path(tempfile.gettempdir()) / "fogen-study-cache"
    d.mkdir(parents=True, exist_ok=True)
    return d


class SampledLoop:
    """The sampled loop of one spec at sampling period h, plant on h/M."""

    def __init__(self, spec_path: str | Path, h: float | None = None, M: int = 10,
                 horizon: float | None = None):
        spec = load_spec(str(spec_path))
        integ = spec.integrator
        h_r = sp.Rational(str(h)) if h is not None else integ.h
        hor = sp.Rational(str(horizon)) if horizon is not None else integ.horizon
        spec = dataclasses.replace(spec, integrator=dataclasses.replace(integ, h=h_r, horizon=hor))
        self.spec = spec
        self.model = build_model(spec)
        self.ctrl = derive(self.model)
        m = self.model
        self.h = float(h_r)
        self.M = int(M)
        self.alpha = float(m.alpha)
        self.decay = float(m.a)
        code = emit(self.ctrl, "double")
        P = m.name
        pl = design_scheme(self.alpha, self.h / self.M, float(hor), float(integ.tol), graded_startup=True)
        ph, pc = render_integrator(pl, f"{P}_pl_fi", m.n, f"{P}_real", "double", double_literal,
                                   const_prefix=f"{P}_pl")
        q = m.q
        nq = sum(q)
        jump = "F[j]" if self.alpha == 1.0 else "0.5 * (F[j] + Fm[j])"
        dist_c = sp.ccode(spec.simulation.d.subs(TIME, sp.Symbol("t", real=True)))
        subs = {"@P@": P, "@U@": P.upper(), "@PLANT_H@": ph, "@PLANT_C@": pc,
                "@THN_LO@": str(nq - q[-1]), "@THN_HI@": str(nq), "@RHO_LO@": str(nq if m.n > 1 else -1),
                "@D_IDX@": str(m.n_est - 1), "@NPAR@": str(NPAR), "@NMET@": str(NMET),
                "@DIST@": dist_c, "@ALPHA@": repr(self.alpha), "@M@": str(self.M), "@JUMP@": jump}
        src = _DRIVER
        for k, v in subs.items():
            src = src.replace(k, v)
        files = dict(code.files)
        files["loop.c"] = src
        lib = load(compile_shared(files, "loop.c"))
        self.lib = lib
        lib.sl_size.restype = ctypes.c_size_t
        lib.sl_init.argtypes = [ctypes.c_void_p] * 6 + [ctypes.c_double] * 3
        lib.sl_init.restype = ctypes.c_int
        lib.sl_run.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p,
                               ctypes.c_void_p, ctypes.c_long]
        lib.sl_run.restype = ctypes.c_long
        lib.sl_metrics.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.sl_metrics.restype = None
        self._size = int(lib.sl_size())
        self.dist = signal_function(spec.simulation.d)
        self._check_dist(dist_c)
        self.ref = reference_signal(spec.simulation.r, m.alpha)
        sim = spec.simulation
        self.x0 = np.array([float(v) for v in sim.x0])
        init = sim.initial_estimates
        self.est0 = np.array([float(v) for vec in init.theta_v for v in vec] + [float(v) for v in init.rho]
                             + [float(init.D)])
        self.theta = np.array([float(v) for vec in sim.theta for v in vec])
        # adaptation gain of each estimate (diagonal of Gamma_i, lambda_i, eta): leakage is
        # D^a est = gain (law/gain - sigma w est), the standard sigma-/e-modification
        self.leak_gain = np.array([float(G[k, k]) for G in m.Gamma for k in range(G.shape[0])]
                                  + [float(v) for v in m.lam] + [float(m.eta)])
        assert self.leak_gain.size == m.n_est
        self._tag = hashlib.sha256(f"{spec.spec_hash}|{sim.r}|{self.alpha}|{self.h}".encode()).hexdigest()[:16]

    def _check_dist(self, dist_c: str) -> None:
        """The C disturbance expression equals the spec's d(t) (away from its jumps)."""
        t = np.array([0.123, 1.7, 9.3, 14.2, 16.1, 33.3, 101.5])
        want = self.dist(t)
        src = "#include <math.h>\ndouble sl_d(double t);\ndouble sl_d(double t) { return " + dist_c + "; }\n"
        lib = load(compile_shared({"d.c": src}, "d.c"))
        lib.sl_d.argtypes = [ctypes.c_double]
        lib.sl_d.restype = ctypes.c_double
        got = np.array([lib.sl_d(float(v)) for v in t])
        if not np.allclose(got, want, rtol=1e-14, atol=1e-14):
            raise RuntimeError(f"C disturbance {dist_c} differs from d(t): {got} vs {want}")

    def k0_function(self):
        """k0(x, r, dr, est) = -du/dx_n with D_hat = 0 (the fast-mode gain without the robust term),
        vectorised over columns."""
        m = self.model
        u = self.ctrl.dag.expand(self.ctrl.u)
        k0 = -sp.diff(u.xreplace({m.D_hat: 0}), m.x[-1])
        args = [*m.x, m.r, m.dr, *(s.symbol for s in m.estimates)]
        return sp.lambdify(args, k0, "numpy")

    def reference(self, k0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """r and D^a r at the sample times (k0 + i) h, i < n (cached on disk per 10^6 samples)."""
        out_r, out_dr = np.empty(n), np.empty(n)
        blk = 1_000_000
        i = 0
        while i < n:
            b = (k0 + i) // blk
            path = _cache_dir() / f"ref-{self._tag}-{b}.npy"
            if path.exists():
                arr = np.load(path)
            else:
                t = (b * blk + np.arange(blk)) * self.h
                arr = np.vstack([self.ref.value(t), self.ref.caputo(t)])
                np.save(path, arr)
            lo = (k0 + i) - b * blk
            take = min(blk - lo, n - i)
            out_r[i:i + take] = arr[0, lo:lo + take]
            out_dr[i:i + take] = arr[1, lo:lo + take]
            i += take
        return out_r, out_dr

    @property
    def log_columns(self) -> list[str]:
        m = self.model
        return (["t", "u", "z1", f"z{m.n}", "D_stored", "D_used", "eps"] + [f"x{i}" for i in range(1, m.n + 1)]
                + [s.name for s in m.estimates])

    def run(self, mod: Modification, t_end: float, t_window: float | None = None,
            log_stride: int = 0, bound: float = 1e6, chunk: int = 200_000,
            D0: float | None = None) -> dict:
        """Run to t_end; metrics over [t_window (default 0.75 t_end), t_end].
        log_stride > 0: log every log_stride-th sample (columns `log_columns`).
        D0: initial D_hat in place of the spec's."""
        n_total = int(round(t_end / self.h))
        tw = 0.75 * t_end if t_window is None else t_window
        state = (ctypes.c_char * self._size)()
        par = mod.par(self.decay, tw, bound)
        r0, dr0 = self.reference(0, 1)
        est0 = self.est0.copy()
        if D0 is not None:
            est0[-1] = D0
        st = self.lib.sl_init(state, self.x0.ctypes.data, est0.ctypes.data, self.theta.ctypes.data,
                              par.ctypes.data, self.leak_gain.ctypes.data, self.h, float(r0[0]), float(dr0[0]))
        if st != 0:
            raise RuntimeError("sl_init failed")
        logs = []
        done = 0
        while done < n_total:
            n = min(chunk, n_total - done)
            r, dr = self.reference(done + 1, n)
            width = len(self.log_columns)
            log = np.zeros(((n // log_stride + 1) * width,)) if log_stride else None
            got = int(self.lib.sl_run(state, n, r.ctypes.data, dr.ctypes.data,
                                      log.ctypes.data if log is not None else None, log_stride))
            if log is not None:
                rows = log.reshape(-1, width)
                logs.append(rows[rows[:, 0] > 0])
            done += got
            if got < n:
                break
        met = np.zeros(NMET)
        self.lib.sl_metrics(state, met.ctypes.data)
        m = dict(zip(MET, met.tolist()))
        span = t_end - tw
        res = {
            "t_end": t_end, "h": self.h, "M": self.M,
            "tv_per_s": m["tv"] / span if m["diverged_at"] < 0 else math.nan,
            "z1_max_lq": m["z1_max"], "z1_rms_lq": math.sqrt(m["z1_sq"] / max(m["count"], 1.0)),
            "zn_max_lq": m["zn_max"], "u_sup": m["u_sup"], "u_sup_lq": m["u_sup_window"],
            "D_used_sup": m["D_used_sup"], "D_stored_sup": m["D_stored_sup"],
            "D_used_final": m["D_used_final"], "D_stored_final": m["D_stored_final"],
            "diverged_at": None if m["diverged_at"] < 0 else m["diverged_at"],
            "est_sup": m["est_sup"], "theta_sup": m["theta_sup"], "rho_sup": m["rho_sup"],
            "x_sup": m["x_sup"], "eps_final": m["eps_final"], "gain_sup": m["gain_sup"],
        }
        if log_stride:
            res["log"] = np.vstack(logs) if logs else np.zeros((0, len(self.log_columns)))
        return res

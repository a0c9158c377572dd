"""The sampled-data study of docs/sampled_design.md: every table there is printed by one
part of this script (markdown on stdout).

    python benchmarks/study_sampled_modifications.py [--part NAME ...] [--quick]

parts: limits, onset, rule, gain, modifications, dbound, leakage, preset (default: all).
--quick shortens the long horizons (1e4 s -> 600 s) for a smoke run.

The loop is benchmarks/sampled_loop.py: plant on h/M (M = 10) with u held, the
controller at t = kh through the emitted C (firmware step order) with the modifications
as run-time parameters.  eps_inf of the boundary layer is the `auto` rule
fogen.fractional.stability.auto_boundary_layer(alpha, h, D_max, k0, margin) with
k0 = c_1 + ... + c_n (-du/dx_n with D_hat = 0 at zero estimates).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sampled_loop import Modification, SampledLoop  # noqa: E402

from fogen.fractional import stability as S  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
EX1 = ROOT / "examples" / "paper_second_order_tracking.yaml"
CHUA = ROOT / "examples" / "chua_hartley.yaml"
EXAMPLES = {"ex1": (EX1, 20.0), "chua": (CHUA, 5.0)}     # spec, D_max of the study
HS = (0.01, 0.001)
MARGIN = 0.5
_LOOPS: dict = {}


def loop(name: str, h: float) -> SampledLoop:
    key = (name, h)
    if key not in _LOOPS:
        _LOOPS[key] = SampledLoop(EXAMPLES[name][0], h=h, M=10, horizon=1e4)
    return _LOOPS[key]


def k0_of(L: SampledLoop) -> float:
    return float(sum(L.model.c))


def auto_eps(L: SampledLoop, D_max: float, margin: float = MARGIN) -> float:
    return S.auto_boundary_layer(L.alpha, L.h, D_max, k0_of(L), margin)


def auto_kappa(L: SampledLoop, margin: float = MARGIN) -> float:
    """kappa of the adaptive layer eps >= kappa h^a D_used: the same slope bound with D_hat(t)
    in place of D_max (eps_inf = kappa h^a D_max is the fixed rule)."""
    return auto_eps(L, 1.0, margin) / L.h ** L.alpha


def fmt(v, nd=3) -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    a = abs(v)
    if a != 0 and (a >= 1e5 or a < 1e-3):
        return f"{v:.2e}"
    return f"{v:.{nd}g}" if a < 1 else f"{v:.{nd + 1}g}"


def table(head: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        out.append("| " + " | ".join(fmt(v) for v in r) + " |")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------

def part_limits(quick: bool) -> str:
    rows = []
    for a in (0.5, 0.9, 0.95, 0.98, 1.0):
        rows.append([a, S.pece_limit_closed_form(a), S.pece_stability_limit(a, memory="full"),
                     S.pece_stability_limit(a, h=0.01, horizon=1e4),
                     S.zoh_limit_closed_form(a), S.zoh_stability_limit(a),
                     S.zoh_stability_limit(a, 10, steps=1024),
                     S.zoh_stability_limit(a, 10, steps=1024, jump="left")])
    return table(["alpha", "Gamma(2+a)", "PECE full (runs)", "PECE fixed h=0.01, T=1e4 (runs)",
                  "ZOH closed form", "ZOH exact (runs)", "ZOH plant PECE h/10 (runs)",
                  "same, jump node = old u"], rows)


def _chatter_onset(t: np.ndarray, u: np.ndarray, h: float, window: float = 0.1) -> float | None:
    """First t from which, for `window` seconds, the second difference of u alternates in
    sign at >= 95 % of the samples (the period-2 mode of the ZOH limit dominates u)."""
    d2 = u[2:] - 2.0 * u[1:-1] + u[:-2]
    alt = (np.sign(d2[1:]) != np.sign(d2[:-1])) & (np.abs(d2[1:]) > 1e-9)
    w = max(int(round(window / h)), 4)
    frac = np.convolve(alt.astype(float), np.ones(w) / w, mode="valid")
    i = np.flatnonzero(frac >= 0.95)
    return float(t[1 + i[0]]) if i.size else None


def part_onset(quick: bool) -> str:
    rows = []
    for name in ("ex1", "chua"):
        for h in HS:
            L = loop(name, h)
            lim = S.zoh_limit_closed_form(L.alpha)
            k0f = L.k0_function()
            cols = L.log_columns
            for decay in (1.0, 0.5, 0.2):
                T = min(60.0, 25.0 / decay)
                res = L.run(Modification(decay=decay), T, log_stride=1)
                lg = res.pop("log")
                t, u = lg[:, 0], lg[:, 1]
                r, dr = L.reference(1, len(t))
                args = ([lg[:, cols.index(f"x{i}")] for i in range(1, L.model.n + 1)] + [r, dr]
                        + [lg[:, cols.index(s.name)] for s in L.model.estimates])
                k0 = k0f(*args)
                D = lg[:, cols.index("D_used")]
                G = (k0 + D / lg[:, cols.index("eps")]) * h ** L.alpha
                ip = np.flatnonzero(G >= lim)
                tp = float(t[ip[0]]) if ip.size else None
                Dp = float(D[ip[0]]) if ip.size else None
                simple = S.onset_time(L.alpha, h, Dp, decay, 0.0, lim) if Dp else None
                obs = _chatter_onset(t, u, h)
                div = L.run(Modification(decay=decay), 600.0)["diverged_at"]
                rows.append([name, h, decay, Dp, float(k0[ip[0]]) if ip.size else None, tp, simple, obs, div])
    return table(["example", "h", "a", "D_hat at t*", "k0 at t*", "t* predicted (k0 + D/eps) h^a = lambda*",
                  "t* issue formula (k0 = 0)", "chatter observed", "diverged at (600 s run)"], rows)


def part_rule(quick: bool) -> str:
    rows = []
    for name in ("ex1", "chua"):
        D_max = EXAMPLES[name][1]
        for h in HS:
            L = loop(name, h)
            T = 40.0 if name == "ex1" else 600.0
            for mu in (0.5, 0.8, 0.9, 1.0, 1.05, 1.1, 1.2, 1.5):
                eps = auto_eps(L, D_max, mu)
                r = L.run(Modification(eps_inf=eps, D_max=D_max, d_mode=3), T, D0=D_max)
                rows.append([name, h, T, mu, eps, (k0_of(L) + D_max / eps) * h ** L.alpha,
                             r["tv_per_s"], r["zn_max_lq"], r["z1_max_lq"], r["u_sup_lq"]])
    return table(["example", "h", "T [s]", "margin mu", "eps_inf", "(k0 + D_max/eps_inf) h^a",
                  "TV(u)/s LQ", "max z_n LQ", "max z1 LQ", "max u LQ"], rows)


def _total_gain_function(L: SampledLoop):
    """-d u_k / d x_n with D_hat = 0, including the estimator's correction
    est_k = C + c_0 law(x_k, est) (the firmware step): k0 + c_0 (-du/dest)(dlaw/dx_n)."""
    m = L.model
    c0 = L.h ** L.alpha / math.gamma(2.0 + L.alpha)
    u = L.ctrl.dag.expand(L.ctrl.u).xreplace({m.D_hat: 0})
    laws = [L.ctrl.dag.expand(f) for f in L.ctrl.adaptive_law]
    est = [s.symbol for s in m.estimates]
    xn = m.x[-1]
    extra = sum(-sp.diff(u, e) * sp.diff(f, xn) for e, f in zip(est, laws) if e != m.D_hat)
    args = [*m.x, m.r, m.dr, *est]
    return sp.lambdify(args, -sp.diff(u, xn) + c0 * extra, "numpy"), sp.lambdify(args, c0 * extra, "numpy")


def part_gain(quick: bool) -> str:
    rows = []
    for name in ("ex1", "chua"):
        D_max = EXAMPLES[name][1]
        for h in HS:
            L = loop(name, h)
            eps = auto_eps(L, D_max)
            res = L.run(Modification(eps_inf=eps, D_max=D_max, d_mode=3), 600.0, log_stride=max(1, int(0.05 / h)))
            lg = res.pop("log")
            cols = L.log_columns
            n = len(lg)
            r, dr = L.ref.value(lg[:, 0]), L.ref.caputo(lg[:, 0])
            args = ([lg[:, cols.index(f"x{i}")] for i in range(1, L.model.n + 1)] + [r, dr]
                    + [lg[:, cols.index(s.name)] for s in L.model.estimates])
            k0 = L.k0_function()(*args) * np.ones(n)
            ktot, kext = (f(*args) * np.ones(n) for f in _total_gain_function(L))
            rows.append([name, h, k0_of(L), float(k0.min()), float(k0.max()), float(np.abs(kext).max()),
                         float(ktot.max()), float(ktot.max() * h ** L.alpha),
                         float((ktot.max() + D_max / eps) * h ** L.alpha)])
    return table(["example", "h", "sum c_i", "k0 min", "k0 max", "max abs(estimator feedthrough)",
                  "max k0 + feedthrough", "times h^a", "(k + D_max/eps_inf) h^a"], rows)


def variants(L: SampledLoop, D_max: float) -> list[tuple[str, Modification]]:
    eps = auto_eps(L, D_max)
    kappa = 1.0 / math.gamma(1.0 + L.alpha)
    return [
        ("paper (eps = e^-at)", Modification()),
        ("issue prototype: eps >= h^a D_hat/Gamma(1+a)", Modification(kappa=kappa)),
        ("layer (auto)", Modification(eps_inf=eps)),
        ("adaptive layer (auto)", Modification(kappa=auto_kappa(L))),
        ("adaptive layer + state clamp", Modification(kappa=auto_kappa(L), D_max=D_max, d_mode=3)),
        ("layer + clamp used D_hat", Modification(eps_inf=eps, D_max=D_max, d_mode=1)),
        ("layer + projection", Modification(eps_inf=eps, D_max=D_max, d_mode=2)),
        ("layer + state clamp", Modification(eps_inf=eps, D_max=D_max, d_mode=3)),
        ("layer + sigma_D 1e-3", Modification(eps_inf=eps, sigma_D=1e-3)),
        ("layer + e-mod 1e-2", Modification(eps_inf=eps, sigma_D=1e-2, e_mod=True)),
        ("layer + dead zone", Modification(eps_inf=eps, dead_zone=True)),
    ]


RES_HEAD = ["TV(u)/s LQ", "max z1 LQ", "sup u", "D_hat used final", "D_hat used sup",
            "D_hat stored sup", "sup theta_hat", "sup rho_hat", "diverged at"]


def res_row(r: dict) -> list:
    return [r["tv_per_s"], r["z1_max_lq"], r["u_sup"], r["D_used_final"], r["D_used_sup"],
            r["D_stored_sup"], r["theta_sup"], r["rho_sup"], r["diverged_at"]]


def part_modifications(quick: bool) -> str:
    out = []
    for name in ("ex1", "chua"):
        D_max = EXAMPLES[name][1]
        for h in HS:
            L = loop(name, h)
            rows = []
            for T in (40.0, 600.0):
                for label, mod in variants(L, D_max):
                    rows.append([label, T] + res_row(L.run(mod, T)))
            out.append(f"**{name}, h = {h}, D_max = {D_max}, eps_inf = {fmt(auto_eps(L, D_max))}**\n\n"
                       + table(["variant", "T [s]"] + RES_HEAD, rows))
    return "\n\n".join(out)


def part_dbound(quick: bool) -> str:
    T = 600.0 if quick else 1e4
    rows = []
    for name in ("ex1",):
        for D_max in (20.0, 10.0):
            for h in HS:
                L = loop(name, h)
                eps = auto_eps(L, D_max)
                for label, mod in [
                    ("(i) clamp the used value", Modification(eps_inf=eps, D_max=D_max, d_mode=1)),
                    ("(ii) projection of the law", Modification(eps_inf=eps, D_max=D_max, d_mode=2)),
                    ("(iii) state clamp via the history", Modification(eps_inf=eps, D_max=D_max, d_mode=3)),
                    ("(ii) + sigma_D 1e-3", Modification(eps_inf=eps, D_max=D_max, d_mode=2, sigma_D=1e-3)),
                    ("(iii) + sigma_D 1e-3", Modification(eps_inf=eps, D_max=D_max, d_mode=3, sigma_D=1e-3)),
                ]:
                    r = L.run(mod, T)
                    rows.append([label, D_max, h, T, r["D_used_sup"], r["D_stored_sup"],
                                 r["D_stored_sup"] - D_max, r["D_stored_final"], r["tv_per_s"], r["z1_max_lq"]])
    return table(["D_hat bound", "D_max", "h", "T [s]", "sup used", "sup stored", "sup stored - D_max",
                  "stored final", "TV(u)/s LQ", "max z1 LQ"], rows)


def part_leakage(quick: bool) -> str:
    T_long = 600.0 if quick else 1e4
    out = []
    rows = []
    for name in ("ex1", "chua"):
        D_max = EXAMPLES[name][1]
        L = loop(name, 0.01)
        eps = auto_eps(L, D_max)
        for sig in (0.0, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2):
            for e_mod, s in ((False, sig), (True, 10.0 * sig)):
                if e_mod and sig == 0.0:
                    continue
                r = L.run(Modification(eps_inf=eps, sigma_D=s, e_mod=e_mod), 600.0)
                rows.append([name, "e-mod" if e_mod else "sigma", s, 600.0] + res_row(r))
        r = L.run(Modification(eps_inf=eps, dead_zone=True), 600.0)
        rows.append([name, "dead zone", "-", 600.0] + res_row(r))
    out.append("D_hat leakage and dead zone, layer (auto), no D_max, h = 0.01\n\n"
               + table(["example", "kind", "sigma_D", "T [s]"] + RES_HEAD, rows))
    rows = []
    for name in ("ex1", "chua"):
        D_max = EXAMPLES[name][1]
        L = loop(name, 0.01)
        eps = auto_eps(L, D_max)
        for st, sr in ((0.0, 0.0), (1e-5, 0.0), (1e-4, 0.0), (1e-3, 0.0), (0.0, 1e-4), (0.0, 1e-3), (1e-4, 1e-4)):
            r = L.run(Modification(eps_inf=eps, D_max=D_max, d_mode=3, sigma_theta=st, sigma_rho=sr), T_long,
                      log_stride=int(round(0.5 * T_long / 0.01)))
            lg = r.pop("log")
            th_cols = [i for i, c in enumerate(L.log_columns) if c.startswith("theta_v")]
            th_half = float(np.abs(lg[0, th_cols]).max()) if len(lg) else math.nan
            rows.append([name, st, sr, T_long, th_half] + res_row(r))
        r = L.run(Modification(eps_inf=eps, D_max=D_max, d_mode=3, dead_zone=True), T_long)
        rows.append([name, "dead zone", "dead zone", T_long, None] + res_row(r))
    out.append("theta_hat / rho_hat leakage on top of layer + state clamp, h = 0.01\n\n"
               + table(["example", "sigma_theta", "sigma_rho", "T [s]", "max abs(theta_hat) at T/2"] + RES_HEAD, rows))
    return "\n\n".join(out)


def part_preset(quick: bool) -> str:
    T_long = 600.0 if quick else 1e4
    rows = []
    for name in ("ex1", "chua"):
        D_max = EXAMPLES[name][1]
        for h in HS:
            L = loop(name, h)
            eps = auto_eps(L, D_max)
            for T in (40.0, T_long):
                for layer, mod in (("fixed", Modification(eps_inf=eps, D_max=D_max, d_mode=3)),
                                   ("adaptive", Modification(kappa=auto_kappa(L), D_max=D_max, d_mode=3))):
                    t0 = time.perf_counter()
                    r = L.run(mod, T)
                    rows.append([name, layer, h, D_max, eps, T] + res_row(r) + [r["est_sup"], r["eps_final"],
                                                                              time.perf_counter() - t0])
    for D_max in (5.0, 10.0, 40.0):
        for h in HS:
            L = loop("ex1", h)
            eps = auto_eps(L, D_max)
            for T in (40.0, 600.0):
                r = L.run(Modification(eps_inf=eps, D_max=D_max, d_mode=3), T)
                rows.append(["ex1", "fixed", h, D_max, eps, T] + res_row(r) + [r["est_sup"], r["eps_final"], None])
    return table(["example", "layer", "h", "D_max", "eps_inf (fixed rule)", "T [s]"] + RES_HEAD
                 + ["sup abs(estimate)", "eps final", "wall [s]"], rows)


PARTS = {"limits": part_limits, "onset": part_onset, "rule": part_rule, "gain": part_gain,
         "modifications": part_modifications, "dbound": part_dbound, "leakage": part_leakage,
         "preset": part_preset}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", action="append", choices=sorted(PARTS))
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    for name in args.part or list(PARTS):
        t0 = time.perf_counter()
        text = PARTS[name](args.quick)
        print(f"### {name}\n\n{text}\n\n(part {name}: {time.perf_counter() - t0:.0f} s)\n", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

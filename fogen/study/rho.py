"""The approximation error rho_{i-1} along a run, and whether it is resolved.

The design replaces D^a alpha_{i-1} by its chain-rule value (docs/method.md#terms-left-to-rho)

    CR_{i-1} = sum_j (d alpha_{i-1}/d x_j) D^a x_j + sum_j (d alpha_{i-1}/d th_{v,j})' D^a th_{v,j},

and rho_{i-1} = CR_{i-1} - D^a alpha_{i-1} is what rho_hat_{i-1} is meant to compensate.
Along a run, CR is evaluated exactly from the CSV columns (CasADi functions of the
derived expressions, the plant right-hand side with the true theta, the adaptive
laws) and D^a alpha_{i-1} by the L1 scheme of the sampled alpha_{i-1}
(fogen.fractional.l1). rho is therefore known only up to the L1 error, estimated by
|D_h - D_2h| (l1_error_series). Rule: over a window, sup |rho| is reported when that
estimate is at most RHO_RESOLVED sup |rho| there, else rho is "not resolved". The
windows are the run after the graded start-up nodes (where D_h and D_2h are the same
sum, so the estimate says nothing) and the last quarter.

rho_hat_{i-1} is not an estimate of a bound on |rho_{i-1}|: its law
D^a rho_hat = lambda z_i makes it a sign-indefinite fractional integral of z_i
(docs/method.md#rho-hat-is-not-a-bound), so no |rho| <= rho_hat test is made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fogen.fractional.l1 import caputo_l1, l1_error_series, uniform_start
from fogen.simulation.metrics import last_quarter, max_abs
from fogen.study.tables import Table
from fogen.study.thresholds import RHO_RESOLVED

RHO_RUNS = ("ex1_stab", "ex1_track_sg", "chua_controlled")   # runs whose rho_{i-1} is analysed


def chain_rule_exprs(ctrl) -> list:
    """CR_{i-1}, i = 2..n: the paper's chain-rule approximation of D^a alpha_{i-1},
        sum_j (d alpha_{i-1}/d x_j) D^a x_j + sum_j (d alpha_{i-1}/d th_{v,j})' D^a th_{v,j},
    with D^a x_j the plant right-hand side and D^a th_{v,j} the adaptive laws."""
    import sympy as sp

    m = ctrl.model
    offsets = np.concatenate([[0], np.cumsum(m.q)]).astype(int)
    out = []
    for i in range(2, m.n + 1):
        cr = sp.Integer(0)
        for j in range(1, i):
            cr += ctrl.dalpha_dx[(i - 1, j)] * ctrl.plant_rhs[j - 1]
            law = ctrl.adaptive_law[offsets[j - 1]:offsets[j]]
            cr += sum((dk * lk for dk, lk in zip(ctrl.dalpha_dtheta[(i - 1, j)], law, strict=True)), sp.Integer(0))
        out.append(cr)
    return out


@dataclass(frozen=True)
class RhoWindow:
    """sup |rho| and the L1 error estimate over one window of a run."""

    sup_rho: float               # measured, resolved or not
    l1_error: float              # max |D_h - D_2h| over the window's compared nodes

    @property
    def ratio(self) -> float:
        """l1_error / sup_rho (0 when both are 0: an exact zero)."""
        if self.sup_rho > 0:
            return self.l1_error / self.sup_rho
        return 0.0 if self.l1_error == 0 else math.inf

    @property
    def resolved(self) -> bool:
        """The rule: l1_error <= RHO_RESOLVED sup |rho| over the window (both finite)."""
        return bool(np.isfinite(self.sup_rho) and self.ratio <= RHO_RESOLVED)


@dataclass
class RhoSeries:
    """rho_{i-1}(t) = CR_{i-1}(t) - D^a alpha_{i-1}(t) along one run, with rho_hat_{i-1}."""

    index: int                   # i - 1
    t: np.ndarray
    chain_rule: np.ndarray       # CR_{i-1}
    caputo: np.ndarray           # D^a alpha_{i-1} by the L1 scheme from the sampled alpha_{i-1}
    rho: np.ndarray              # NaN at t_0 (the L1 sum is empty there)
    rho_hat: np.ndarray
    error_nodes: np.ndarray      # indices k where the L1 error is estimated (l1_error_series)
    error: np.ndarray            # |D_h - D_2h| of D^a alpha_{i-1} at those nodes

    @property
    def after_start(self) -> np.ndarray:
        """Mask of the nodes from the first uniform one on (t_0 excluded)."""
        k = np.arange(self.t.size)
        return (k >= uniform_start(self.t)) & (k > 0)

    def window(self, mask: np.ndarray) -> RhoWindow:
        mask = np.asarray(mask, dtype=bool)
        err = self.error[mask[self.error_nodes]]
        return RhoWindow(max_abs(self.rho, mask), float(np.max(err)) if err.size else math.nan)

    def summary(self) -> dict[str, float | bool | None]:
        """sup_chain_rule, sup_caputo (t > t_0); sup_rho_hat, min_rho_hat, rho_hat_final; and
        for the whole run after start-up ("") and the last quarter ("_lq"): sup_rho (None
        when not resolved), l1_error, l1_error_ratio = l1_error / measured sup |rho|, resolved."""
        after0 = np.arange(self.t.size) > 0
        out: dict[str, float | bool | None] = {
            "sup_chain_rule": max_abs(self.chain_rule, after0),
            "sup_caputo": max_abs(self.caputo, after0),
            "sup_rho_hat": max_abs(self.rho_hat),
            "min_rho_hat": float(np.min(self.rho_hat)),
            "rho_hat_final": float(self.rho_hat[-1]),
        }
        for suffix, mask in (("", self.after_start), ("_lq", last_quarter(self.t) & after0)):
            w = self.window(mask)
            out[f"sup_rho{suffix}"] = w.sup_rho if w.resolved else None
            out[f"l1_error{suffix}"] = w.l1_error
            out[f"l1_error_ratio{suffix}"] = w.ratio
            out[f"resolved{suffix}"] = w.resolved
        return out


def theta_values(sim) -> dict[str, float]:
    """True parameters by symbol name (theta{i}_{k}), from a SimulationSpec."""
    return {f"theta{i}_{k}": float(v) for i, vec in enumerate(sim.theta, start=1) for k, v in enumerate(vec, start=1)}


def rho_analysis(ctrl, theta: dict[str, float], table: Table) -> list[RhoSeries]:
    """rho_{i-1}(t), i = 2..n, along the run in `table`: CR_{i-1} from CasADi functions of
    the derived expressions evaluated at the CSV columns (true theta, the run's u and d),
    D^a alpha_{i-1} by caputo_l1 of the alpha_{i-1} column, its error by l1_error_series."""
    from fogen.codegen.numeric import casadi_function

    m = ctrl.model
    if m.n < 2:
        return []
    exprs = chain_rule_exprs(ctrl)
    f, base = casadi_function(ctrl, exprs)
    N = table.data.shape[0]
    rows = []
    for b in base:
        if b.name in table.columns:
            rows.append(table.col(b.name))
        elif b.name in theta:
            rows.append(np.full(N, theta[b.name]))
        else:
            raise ValueError(f"{table.path.name}: no column or parameter for {b.name}")
    cr = np.array(f.map(N)(np.vstack(rows))).reshape(len(exprs), N)
    alpha = float(m.alpha)
    out = []
    for i in range(2, m.n + 1):
        a_col = table.col(f"alpha{i - 1}")
        cap = caputo_l1(table.t, a_col, alpha)
        rho = cr[i - 2] - cap
        rho[0] = math.nan          # the L1 sum is empty at t_0
        nodes, err = l1_error_series(table.t, a_col, alpha)
        out.append(RhoSeries(i - 1, table.t, cr[i - 2], cap, rho, table.col(f"rho{i - 1}"), nodes, err))
    return out

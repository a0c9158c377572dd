"""Implicit product-trapezoidal corrector for D^alpha Y = F(t, Y), solved by Newton.

The fixed-memory history of `FixedMemoryIntegrator` (fixed_memory.py) gives,
at every node t_{n+1}, the known part C_{n+1} and the implicit weight c_0
(h^alpha/Gamma(alpha+2) on the uniform grid, the start-up row's last weight
inside the graded block).  The explicit PECE evaluates F once at the
predictor; here the corrector equation itself is solved,

    G(y) = y - C_{n+1} - c_0 F(t_{n+1}, y) = 0,
    y <- y - s (I - c_0 J(t_{n+1}, y))^{-1} G(y),    J = dF/dY (user-supplied),

(s = 1, halved while |G| does not decrease),

from the predictor y^P = C_{n+1} + c_0 F_n, and the converged y and F(t_{n+1}, y)
are committed.  Same grid, weights and memory as the explicit scheme; only
the treatment of the newest value differs, so on problems where both are
stable they agree to the predictor defect (O(h^(1+2 alpha)) per step), and
the implicit one has no step restriction of the kind
lambda h^alpha < Gamma(2+alpha) (stability.py) on D^alpha y = -lambda y.
alpha = 1 is the trapezoidal rule (A-stable).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from fogen.fractional.fixed_memory import FixedMemoryIntegrator, FixedMemoryScheme

RHS = Callable[[float, np.ndarray], np.ndarray]
JAC = Callable[[float, np.ndarray], np.ndarray]


MAX_HALVINGS = 60


class NewtonFailure(RuntimeError):
    """The corrector equation was not solved within max_iter Newton steps."""


class ImplicitFixedMemoryIntegrator(FixedMemoryIntegrator):
    """FixedMemoryIntegrator whose corrector is solved exactly (Newton) instead of
    being evaluated once at the predictor.  Call `step(F, J)` per node."""

    def known_part(self) -> np.ndarray:
        """C_{n+1}: everything in y_{n+1} except c_0 F(t_{n+1}, y_{n+1})."""
        return self.C.copy()

    def implicit_weight(self) -> float:
        """c_0 of the next node."""
        return float(self._implicit_weight())

    def solve_corrector(self, t: float, F: RHS, J: JAC, tol: float = 1e-12,
                        max_iter: int = 20) -> tuple[np.ndarray, int]:
        """y with y = C + c_0 F(t, y), by Newton from the predictor, the step halved (up to
        MAX_HALVINGS times) while it does not reduce |G|_2 (needed for steep F, e.g. a
        smooth sign with a thin layer).  Stops when a full step has |dy|_inf <= tol (1 + |y|_inf);
        returns (y, Newton steps)."""
        C = self.C
        w = self.implicit_weight()
        eye = np.eye(self.dim)

        def residual(y):
            return y - C - w * np.asarray(F(t, y), dtype=float).ravel()

        y = self.predict()
        g = residual(y)
        for it in range(1, max_iter + 1):
            A = eye - w * np.atleast_2d(np.asarray(J(t, y), dtype=float))
            dy = np.linalg.solve(A, -g)
            if np.max(np.abs(dy)) <= tol * (1.0 + np.max(np.abs(y))):
                return y + dy, it
            norm = np.linalg.norm(g)
            step = 1.0
            for _ in range(MAX_HALVINGS):
                g_new = residual(y + step * dy)
                if np.all(np.isfinite(g_new)) and np.linalg.norm(g_new) < norm:
                    break
                step *= 0.5
            y = y + step * dy
            g = residual(y)
            if not np.all(np.isfinite(g)):
                break
        raise NewtonFailure(f"implicit corrector at t = {t:g}: no convergence in {max_iter} Newton steps")

    def step(self, F: RHS, J: JAC, tol: float = 1e-12, max_iter: int = 20) -> tuple[float, np.ndarray, int]:
        """Advance one node: returns (t, y, Newton steps)."""
        t = self.next_time()
        y, iters = self.solve_corrector(t, F, J, tol, max_iter)
        self.commit(y, F(t, y))
        return t, y, iters


def solve_implicit(scheme: FixedMemoryScheme, F: RHS, J: JAC, y0, n_steps: int,
                   graded_startup: bool = True, tol: float = 1e-12, max_iter: int = 20):
    """Run the implicit integrator to t = n_steps h.
    Returns (t, y, iters): nodes (start-up substeps included), y of shape (nodes, dim),
    Newton steps per node (0 at t = 0)."""
    y0 = np.atleast_1d(np.asarray(y0, dtype=float))
    it = ImplicitFixedMemoryIntegrator(scheme, y0, F(0.0, y0), graded_startup)
    ts, ys, ns = [0.0], [y0.copy()], [0]
    t_end = n_steps * scheme.h * (1 + 1e-12)
    while it.next_time() <= t_end:
        t, y, k = it.step(F, J, tol, max_iter)
        ts.append(t)
        ys.append(y)
        ns.append(k)
    return np.array(ts), np.array(ys), np.array(ns)

"""Implicit methods for D^alpha y = F(t, y): the corrector equation solved by one damped
Newton (`damped_newton`) instead of evaluated once at the predictor.

Fixed memory (`ImplicitFixedMemoryTrapezoid`, `ImplicitFixedMemoryIntegrator`).  The
fixed-memory history of `FixedMemoryIntegrator` (fixed_memory.py) gives, at every node
t_{n+1}, the known part C_{n+1} and the implicit weight c_0 (h^alpha/Gamma(alpha+2) on the
uniform grid, the start-up row's last weight inside the graded block); the corrector

    G(y) = y - C_{n+1} - c_0 F(t_{n+1}, y) = 0

is solved from the predictor y^P = C_{n+1} + c_0 F_n and the converged y and F(t_{n+1}, y)
are committed.  Same grid, weights and memory as the explicit scheme; only the treatment
of the newest value differs, so on problems where both are stable they agree to the
predictor defect (O(h^(1+2 alpha)) per step), and the implicit one has no step restriction
of the kind lambda h^alpha < Gamma(2+alpha) (stability.py) on D^alpha y = -lambda y.
alpha = 1 is the trapezoidal rule (A-stable).

Full memory with algebraic unknowns (`ImplicitBackwardEuler`, `ImplicitFullMemoryTrapezoid`:
the continuous-time references of fogen.simulation.implicit).  On the uniform grid t_q = q h

    Y_q = Y_0 + sum_{j < q} w_{q,j} F_j + w_0 F(t_q, Y_q, A_q),   H(t_q, Y_q, A_q) = 0     (*)

with either product rule (F replaced by a piecewise-constant or piecewise-linear
interpolant, the kernel (t - s)^(alpha-1)/Gamma(alpha) integrated exactly; weights.py):

  backward Euler  product rectangle, right end point: w_{q,j} = b_{q-j} for j >= 1 (F_0
                  unused), w_0 = b_0 = h^a/Gamma(1+a); order 1.  On D^a y = -lambda y its
                  amplification tends to 0 as lambda h^a -> infinity (L-stable-like): a very
                  stiff mode is damped.
  trapezoid       product trapezoid (w_0 = h^a/Gamma(2+a)): the explicit PECE's corrector
                  solved exactly; order 1 + a on E_a(-t^a).  A-stable-like, not L-stable (at
                  a = 1 the trapezoidal rule, amplification -> -1): a very stiff mode
                  alternates instead of being damped.

(*) is solved at every node from the predictor (C + w_0 F_{q-1}, the last A); where Newton
stalls, from the caller's restart values of A.  The history sums run by online fast
convolution (product_integration.online_convolution), O(N log^2 N) for N nodes.

Newton.  W <- W - s R'(W)^{-1} R(W), s = 1, halved (up to MAX_HALVINGS times) while |R|_2
does not decrease; converged when a full step has |dW|_inf <= tol (1 + |W|_inf).  A step
that is not finite or that no halving makes decrease |R|, or max_iter steps without
convergence, raise NewtonStall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fogen.fractional.fixed_memory import FixedMemoryIntegrator, FixedMemoryMethod
from fogen.fractional.methods import JAC, RHS, Method, Order, Solution
from fogen.fractional.product_integration import online_convolution
from fogen.fractional.weights import rectangle_weights, uniform_weights

MAX_HALVINGS = 60
NEWTON_TOL = 1e-12


class NewtonStall(RuntimeError):
    """Newton did not solve the corrector equation at one node."""

    def __init__(self, t: float, iters: int, residual: float):
        super().__init__(f"implicit corrector: Newton did not converge at t = {t:.6g} "
                         f"({iters} steps, |R| = {residual:.3g})")
        self.t, self.iters, self.residual = t, iters, residual


def residual_norm(R: np.ndarray) -> float:
    """|R|_2, inf when R is not finite (scaled: no overflow for large finite entries)."""
    if not np.all(np.isfinite(R)):
        return math.inf
    big = float(np.max(np.abs(R))) if R.size else 0.0
    return big * float(np.linalg.norm(R / big)) if big > 0.0 else 0.0


def damped_newton(system, w: np.ndarray, t: float, tol: float, max_iter: int,
                  project=None) -> tuple[np.ndarray, int]:
    """R(w) = 0 from w (module docstring): system(w) -> (R(w), R'(w)); project(w) -> w is
    applied to every iterate (bounds).  Returns (w, Newton steps); raises NewtonStall (at
    time t)."""
    R, JR = system(w)
    it = 0
    for it in range(1, max_iter + 1):
        dw = np.linalg.solve(JR, -R)
        if not np.all(np.isfinite(dw)):
            break
        if np.max(np.abs(dw)) <= tol * (1.0 + np.max(np.abs(w))):
            w = w + dw
            return (w if project is None else project(w)), it
        norm = residual_norm(R)
        step = 1.0
        for _ in range(MAX_HALVINGS):
            trial = w + step * dw
            if project is not None:
                trial = project(trial)
            R_new, JR_new = system(trial)
            if residual_norm(R_new) < norm:
                break
            step *= 0.5
        else:
            break
        w, R, JR = trial, R_new, JR_new
    raise NewtonStall(t, it, residual_norm(R))


# -- fixed memory ------------------------------------------------------------------------

class ImplicitFixedMemoryIntegrator(FixedMemoryIntegrator):
    """FixedMemoryIntegrator whose corrector is solved exactly (Newton) instead of
    being evaluated once at the predictor.  Call `step(F, J)` per node."""

    def known_part(self) -> np.ndarray:
        """C_{n+1}: everything in y_{n+1} except c_0 F(t_{n+1}, y_{n+1})."""
        return self.C.copy()

    def implicit_weight(self) -> float:
        """c_0 of the next node."""
        return float(self._implicit_weight())

    def solve_corrector(self, t: float, F: RHS, J: JAC, tol: float = NEWTON_TOL,
                        max_iter: int = 20) -> tuple[np.ndarray, int]:
        """y with y = C + c_0 F(t, y), by damped Newton from the predictor (the halving is
        needed for steep F, e.g. a smooth sign with a thin layer); returns (y, Newton steps)."""
        C = self.C
        w = self.implicit_weight()
        eye = np.eye(self.dim)

        def system(y):
            G = y - C - w * np.asarray(F(t, y), dtype=float).ravel()
            return G, eye - w * np.atleast_2d(np.asarray(J(t, y), dtype=float))

        return damped_newton(system, self.predict(), t, tol, max_iter)

    def step(self, F: RHS, J: JAC, tol: float = NEWTON_TOL, max_iter: int = 20) -> tuple[float, np.ndarray, int]:
        """Advance one node: returns (t, y, Newton steps)."""
        t = self.next_time()
        y, iters = self.solve_corrector(t, F, J, tol, max_iter)
        self.commit(y, F(t, y))
        return t, y, iters


@dataclass(frozen=True)
class ImplicitFixedMemoryTrapezoid(FixedMemoryMethod):
    """The fixed-memory product-trapezoid corrector solved by Newton at every node (the
    emitted scheme's grid, weights and memory)."""
    newton_tol: float = NEWTON_TOL
    newton_max_iter: int = 20

    implicit = True
    order = Order(2.0)

    def _run(self, f, jacobian, y0, n_steps) -> Solution:
        it = ImplicitFixedMemoryIntegrator(self.scheme, y0, f(0.0, y0), self.graded_startup)
        ts, ys, ns, flags = [0.0], [y0.copy()], [0], [False]
        t_end = n_steps * self.scheme.h * (1 + 1e-12)
        while it.next_time() <= t_end:
            t, y, k = it.step(f, jacobian, self.newton_tol, self.newton_max_iter)
            ts.append(t)
            ys.append(y)
            ns.append(k)
            flags.append(it.beyond_horizon())
        return Solution(np.array(ts), np.array(ys), newton=np.array(ns), beyond=np.array(flags))


# -- full memory, algebraic unknowns --------------------------------------------------------

@dataclass
class ImplicitRun:
    t: np.ndarray                 # nodes reached, q h
    Y: np.ndarray                 # the states there, shape (len(t), dim)
    A: np.ndarray                 # the algebraic unknowns there, shape (len(t), k)
    newton: np.ndarray            # Newton steps per node (0 at t = 0)
    stall: NewtonStall | None     # why the run ended early, if Newton did
    restarted: int = 0            # nodes solved only from a restart value of the algebraic unknowns


@dataclass(frozen=True)
class ImplicitProductRule(Method):
    """Base of the two full-memory implicit product rules (module docstring, (*)).  Besides
    solve(), solve_dae() takes algebraic unknowns and the hooks of the joint loop."""
    alpha: float
    h: float
    newton_tol: float = NEWTON_TOL
    newton_max_iter: int = 50

    rule: ClassVar[str]
    memory = "full"
    implicit = True
    supports_algebraic = True

    def history_weights(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(weights by distance d = 0..n, weight of F_0 at each node q = 0..n)."""
        raise NotImplementedError

    def _run(self, f, jacobian, y0, n_steps) -> Solution:
        def fj(q, t, y, a):
            return f(t, y), np.zeros(0), jacobian(t, y), np.zeros((0, y.size))

        res = self.solve_dae(fj, y0, n_steps)
        if res.stall is not None:
            raise res.stall
        return Solution(res.t, res.Y, newton=res.newton)

    def solve_dae(self, fj, y0, n_steps: int, a0=(), stop=None, bounds: tuple[float, float] | None = None,
                  restarts=None, clamp=None) -> ImplicitRun:
        """D^alpha y = F(t, y, a), H(t, y, a) = 0 on t_q = q h, q = 0..n_steps.  fj(q, t, y, a) ->
        (F, H, dF/d[y; a], dH/d[y; a]) at node q (q indexes the caller's precomputed inputs);
        a0: the algebraic unknowns at t = 0 (none for a plain ODE: H and its Jacobian then have
        0 rows).  stop(q, y) -> True ends the run after node q (divergence); bounds: every Newton
        iterate of the algebraic unknowns is projected onto [lower, upper]; restarts(q, t, y) ->
        further starting values of the algebraic unknowns, tried in turn where Newton stalls;
        clamp(y, F, C, w0) -> (y, F): applied to each solved node before it is committed (a
        projection through the history: a clamped component commits F = (y - C)/w0, the value
        that solves (*) at the clamped y).  A node Newton solves from no start ends the run
        (ImplicitRun.stall)."""
        y0 = np.atleast_1d(np.asarray(y0, dtype=float))
        a0 = np.asarray(a0, dtype=float).ravel()
        h, tol, max_iter = float(self.h), self.newton_tol, self.newton_max_iter
        dim, k = y0.size, a0.size
        ker, right0 = self.history_weights(n_steps)
        w = float(ker[0])
        f0 = np.asarray(fj(0, 0.0, y0, a0)[0], dtype=float).ravel()
        Y = np.empty((n_steps + 1, dim))
        A = np.empty((n_steps + 1, k))
        Y[0], A[0] = y0, a0
        newton = np.zeros(n_steps + 1, dtype=int)
        lhs = np.hstack([np.eye(dim), np.zeros((dim, k))])
        lower, upper = bounds if bounds is not None else (-np.inf, np.inf)
        state = {"f": f0, "a": a0, "done": 0, "stall": None, "restarted": 0}

        class _Stop(Exception):
            pass

        def residual(q, t, C, W):
            F, H, JF, JH = fj(q, t, W[:dim], W[dim:])
            return F, np.concatenate([W[:dim] - C - w * F, H]), np.vstack([lhs - w * JF, JH])

        def project(W):
            W[dim:] = np.clip(W[dim:], lower, upper)
            return W

        def newton_solve(q: int, t: float, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
            """From the predictor and the last algebraic unknowns; if Newton stalls there, again
            from each of restarts(q, t, predictor); returns (W, F there, Newton steps)."""
            y_pred = C + w * state["f"]

            def starts():
                yield state["a"]
                for a in (restarts(q, t, y_pred) if restarts is not None else ()):
                    yield np.clip(a, lower, upper)

            first = None
            for i, a_start in enumerate(starts()):
                try:
                    W, iters = damped_newton(lambda W: residual(q, t, C, W)[1:], np.concatenate([y_pred, a_start]),
                                             t, tol, max_iter, project)
                except NewtonStall as exc:
                    first = exc if first is None else first
                    continue
                if i:
                    state["restarted"] += 1
                return W, residual(q, t, C, W)[0], iters
            raise first

        def step(u: int, accs):
            q = u + 1
            t = q * h
            C = y0 + right0[q] * f0 + accs[0]
            try:
                W, F, iters = newton_solve(q, t, C)
            except NewtonStall as exc:
                state["stall"] = exc
                raise _Stop from None
            if clamp is not None:
                y, F = clamp(W[:dim].copy(), F.copy(), C, w)
                W = np.concatenate([y, W[dim:]])
            Y[q], A[q], newton[q] = W[:dim], W[dim:], iters
            state["f"], state["a"], state["done"] = F, W[dim:], q
            if stop is not None and stop(q, W[:dim]):
                raise _Stop
            return F

        try:
            online_convolution(n_steps, dim, [ker], step)
        except _Stop:
            pass
        done = state["done"]
        return ImplicitRun(h * np.arange(done + 1), Y[:done + 1], A[:done + 1], newton[:done + 1],
                           state["stall"], state["restarted"])


@dataclass(frozen=True)
class ImplicitBackwardEuler(ImplicitProductRule):
    """Fractional backward Euler: the implicit product rectangle (right end point)."""
    rule = "euler"
    order = Order(1.0)

    def history_weights(self, n):
        return rectangle_weights(float(self.alpha), float(self.h), n), np.zeros(n + 1)


@dataclass(frozen=True)
class ImplicitFullMemoryTrapezoid(ImplicitProductRule):
    """The product trapezoid's corrector solved exactly, full memory."""
    rule = "trapezoid"
    order = Order(2.0)

    def history_weights(self, n):
        return uniform_weights(float(self.alpha), float(self.h), n)   # c[d]: full hat; R[q]: right half at t = 0


#: ImplicitProductRule by its rule
PRODUCT_RULES = {cls.rule: cls for cls in (ImplicitBackwardEuler, ImplicitFullMemoryTrapezoid)}

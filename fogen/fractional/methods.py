"""The integration methods of fogen/fractional, one dataclass each, with one `solve()`.

A method is a discretisation of D^alpha y = f(t, y), y(0) = y0 (Caputo, 0 < alpha <= 1)
on the step h, fully specified by its fields (alpha and h, or the designed scheme that
holds them, and its options).  Every method class says what it is (`memory`, `implicit`,
`on_target`), what it supports (`supports_graded_startup`, `supports_algebraic`) and its
order on smooth solutions (`order`), and runs through the same call,

    method.solve(f, y0, n_steps, jacobian=None) -> Solution

(jacobian(t, y) = df/dy, required by the implicit methods and refused by the explicit
ones).  The methods:

    FixedMemoryPECE               fixed_memory.py          the emitted C's scheme (Python twin)
    FullMemoryPECE                product_integration.py   the same PECE on full memory (reference)
    AdamsBashforthMoulton         abm.py                   Diethelm-Ford-Freed (baseline)
    GrunwaldLetnikov              grunwald.py              short memory (baseline)
    ImplicitFixedMemoryTrapezoid  implicit.py              the PECE's corrector solved by Newton
    ImplicitBackwardEuler         implicit.py              product rectangle, full memory, algebraic
    ImplicitFullMemoryTrapezoid   implicit.py              product trapezoid, full memory, algebraic
                                                           (the two continuous-time references)

`capability_table` renders what each supports (docs/integrator.md#methods).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

RHS = Callable[[float, np.ndarray], np.ndarray]
JAC = Callable[[float, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Order:
    """min(cap, constant + per_alpha alpha): a method's order of convergence on smooth solutions."""
    constant: float
    per_alpha: float = 0.0
    cap: float | None = None

    def at(self, alpha: float) -> float:
        p = self.constant + self.per_alpha * alpha
        return p if self.cap is None else min(self.cap, p)

    def __str__(self) -> str:
        text = f"{self.constant:g}" if not self.per_alpha else (
            f"{self.constant:g} + {'' if self.per_alpha == 1 else f'{self.per_alpha:g}'}α")
        return text if self.cap is None else f"min({self.cap:g}, {text})"


@dataclass(frozen=True)
class Solution:
    t: np.ndarray                       # the nodes (start-up substeps included), from 0
    y: np.ndarray                       # y there, shape (len(t), dim)
    newton: np.ndarray | None = None    # implicit methods: Newton steps per node (0 at t = 0)
    beyond: np.ndarray | None = None    # fixed memory: the beyond_horizon flag after each node


@dataclass(frozen=True)
class Method:
    """Base of the method dataclasses: the class attributes say what a method is, what it
    supports and its order; subclasses have `alpha` and `h` (fields, or properties of their
    scheme) and implement `_run`."""
    memory: ClassVar[str]               # "full" | "fixed" (kernel compressed) | "short" (truncated)
    implicit: ClassVar[bool]            # the corrector equation solved by damped Newton: needs df/dy
    order: ClassVar[Order]              # on smooth solutions
    on_target: ClassVar[bool] = False   # the scheme the emitted C runs
    supports_graded_startup: ClassVar[bool] = False   # graded start-up substeps near t = 0
    supports_algebraic: ClassVar[bool] = False        # algebraic unknowns solved with the state (solve_dae)

    def solve(self, f: RHS, y0, n_steps: int, jacobian: JAC | None = None) -> Solution:
        """Integrate D^alpha y = f(t, y), y(0) = y0, to t = n_steps h."""
        if self.implicit and jacobian is None:
            raise ValueError(f"{type(self).__name__} is implicit: solve() needs the jacobian df/dy")
        if not self.implicit and jacobian is not None:
            raise ValueError(f"{type(self).__name__} is explicit: it takes no jacobian")
        return self._run(f, jacobian, np.atleast_1d(np.asarray(y0, dtype=float)), int(n_steps))

    def _run(self, f: RHS, jacobian: JAC | None, y0: np.ndarray, n_steps: int) -> Solution:
        raise NotImplementedError


def capability_table(methods, alphas=(0.3, 0.5, 0.9)) -> str:
    """Markdown table of the method classes: where each lives, what it is and supports, its
    order on smooth solutions (formula and value at each of alphas)."""
    def yes(flag):
        return "yes" if flag else "-"

    head = ("| method | module | memory | implicit | graded start-up | algebraic unknowns | on target "
            "| order (smooth y) | " + " | ".join(f"α = {a:g}" for a in alphas) + " |")
    rows = [head, "|" + "---|" * (8 + len(alphas))]
    for m in methods:
        rows.append(f"| `{m.__name__}` | `{m.__module__.rsplit('.', 1)[-1]}.py` | {m.memory} | {yes(m.implicit)} | "
                    f"{yes(m.supports_graded_startup)} | {yes(m.supports_algebraic)} | {yes(m.on_target)} | "
                    f"{m.order} | " + " | ".join(f"{m.order.at(a):g}" for a in alphas) + " |")
    return "\n".join(rows)

"""Fractional integrator for D^alpha y = f(t, y) (Caputo, 0 < alpha <= 1).

    methods.py             the method dataclasses' base, Order, Solution, capability_table
    weights.py             every rule's weights: product trapezoid, rectangle, L1, GL (double and exact)
    kernel.py              sum-of-exponentials design of t^(alpha-1)/Gamma(alpha); SOEScheme
    product_integration.py FullMemoryPECE (reference), its grid, the online convolution
    fixed_memory.py        scheme design + Python twin of the C integrator; FixedMemoryPECE
    implicit.py            damped Newton; ImplicitFixedMemoryTrapezoid, ImplicitBackwardEuler,
                           ImplicitFullMemoryTrapezoid (algebraic unknowns: solve_dae)
    abm.py                 AdamsBashforthMoulton: Diethelm-Ford-Freed PECE (baseline, full memory)
    grunwald.py            GrunwaldLetnikov with short memory (baseline)
    differentiator.py      fixed-memory Caputo differentiator of a sampled signal (L1 + SOE)
    l1.py                  the L1 Caputo derivative of a logged series
    stability.py           stability limits of the integrator and of the sampled loop

No C here: the integrator and the differentiator are printed by the C backend
(fogen.codegen.integrator_c, fogen.codegen.differentiator_c). See docs/integrator.md.
"""

from fogen.fractional.abm import AdamsBashforthMoulton
from fogen.fractional.differentiator import (
    DifferentiatorScheme,
    FixedMemoryDifferentiator,
    design_differentiator,
)
from fogen.fractional.fixed_memory import (
    FixedMemoryIntegrator,
    FixedMemoryPECE,
    FixedMemoryScheme,
    Startup,
    design_scheme,
)
from fogen.fractional.grunwald import GrunwaldLetnikov
from fogen.fractional.implicit import (
    ImplicitBackwardEuler,
    ImplicitFixedMemoryTrapezoid,
    ImplicitFullMemoryTrapezoid,
    NewtonStall,
)
from fogen.fractional.kernel import SOE, SOEScheme, design_soe
from fogen.fractional.methods import Method, Order, Solution
from fogen.fractional.product_integration import FullMemoryPECE

#: every method class, in the order of docs/integrator.md#methods
METHODS = (FixedMemoryPECE, FullMemoryPECE, AdamsBashforthMoulton, GrunwaldLetnikov,
           ImplicitFixedMemoryTrapezoid, ImplicitBackwardEuler, ImplicitFullMemoryTrapezoid)

__all__ = [
    "METHODS",
    "SOE",
    "AdamsBashforthMoulton",
    "DifferentiatorScheme",
    "FixedMemoryDifferentiator",
    "FixedMemoryIntegrator",
    "FixedMemoryPECE",
    "FixedMemoryScheme",
    "FullMemoryPECE",
    "GrunwaldLetnikov",
    "ImplicitBackwardEuler",
    "ImplicitFixedMemoryTrapezoid",
    "ImplicitFullMemoryTrapezoid",
    "Method",
    "NewtonStall",
    "Order",
    "SOEScheme",
    "Solution",
    "Startup",
    "design_differentiator",
    "design_scheme",
    "design_soe",
]

"""Fractional integrator for D^alpha y = f(t, y) (Caputo, 0 < alpha <= 1).

    kernel.py              sum-of-exponentials design of t^(alpha-1)/Gamma(alpha)
    product_integration.py product-trapezoidal weights, full-memory reference
    fixed_memory.py        scheme design + Python twin of the C integrator
    abm.py                 Diethelm-Ford-Freed ABM PECE (baseline, full memory)
    grunwald.py            Grunwald-Letnikov with short memory (baseline)
    differentiator.py      fixed-memory Caputo differentiator of a sampled signal (L1 + SOE)
    c_render.py            C rendering (templates/fracint.{h,c}.j2, fracdiff.{h,c}.j2)
    c_harness.py           build + ctypes driver (tests, benchmarks)

See docs/integrator.md.
"""

from fogen.fractional.c_render import double_literal, render_differentiator, render_integrator
from fogen.fractional.differentiator import (
    DifferentiatorScheme,
    FixedMemoryDifferentiator,
    design_differentiator,
)
from fogen.fractional.fixed_memory import (
    FixedMemoryIntegrator,
    FixedMemoryScheme,
    Startup,
    design_scheme,
    solve_fixed_memory,
)
from fogen.fractional.kernel import SOE, design_soe
from fogen.fractional.product_integration import solve_full_memory

__all__ = [
    "SOE",
    "DifferentiatorScheme",
    "FixedMemoryDifferentiator",
    "design_differentiator",
    "render_differentiator",
    "FixedMemoryIntegrator",
    "FixedMemoryScheme",
    "Startup",
    "design_scheme",
    "design_soe",
    "double_literal",
    "render_integrator",
    "solve_fixed_memory",
    "solve_full_memory",
]

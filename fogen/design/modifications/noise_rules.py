"""The design rules that read the measurement noise (docs/method.md#noise-aware-boundary-layer,
docs/method.md#dead-zone), on the nominal chain at zero estimates: the noise on z_n and the
slope of the robust term that trades the disturbance it rejects against the noise it passes.
Used by the boundary layer and the dead zone (boundary_layer.py, dead_zone.py).
"""

from __future__ import annotations

import math

DEAD_ZONE_SIGMAS = 3      # dead_zone: auto: the zone is this many noise std of z_n wide


def chain_rows(c) -> tuple[list[float], list[float]]:
    """(t_n, a_n): z_n = t_n x and v_n = a_n x, the last error and the control law without its robust
    term (v = g u), of the backstepping recursion on the nominal chain D^a x_i = x_{i+1}, D^a x_n = v
    at zero estimates and r = 0 (the same linearisation that gives k0 = c_1 + ... + c_n = -a_n[n]):
    z_1 = x_1, alpha_1 = -c_1 z_1; z_i = x_i - alpha_{i-1}, alpha_i = -z_{i-1} - c_i z_i - zeta_i with
    zeta_i = -sum_j (d alpha_{i-1} / d x_j) x_{j+1}; v_n = alpha_n."""
    n = len(c)
    unit = [[1.0 if j == i else 0.0 for j in range(n)] for i in range(n)]
    z = [unit[0]]
    alpha = [[-float(c[0]) * v for v in z[0]]]
    for i in range(1, n):
        z.append([e - a for e, a in zip(unit[i], alpha[i - 1])])
        shifted = [0.0] + alpha[i - 1][:-1]          # sum_j (d alpha / d x_j) x_{j+1}: coefficient of x_{j+1}
        alpha.append([-zp - float(c[i]) * zi + s for zp, zi, s in zip(z[i - 1], z[i], shifted)])
    return z[-1], alpha[-1]


def noise_on_zn(c, std) -> float:
    """The std of the noise on z_n, ||t_n o std|| (the nominal chain at zero estimates)."""
    t_n, _ = chain_rows(c)
    return sum((t * float(s)) ** 2 for t, s in zip(t_n, std)) ** 0.5


def noise_slope(c, std, D: float) -> float:
    """The slope s = D_max / eps_inf that minimises J(s) = (k0 D / (k0 + s))^2 + ||(a_n - s t_n) o std||^2:
    the disturbance the robust term leaves to the error-driven feedback (within the layer the robust
    term carries s / (k0 + s) of it) against the noise the control then carries (its noise gain
    ||dv/dx|| weighted by the std of each x_i), both in the units of v = g u. J' is increasing, so
    the root of J' is the minimum (bisection)."""
    t_n, a_n = chain_rows(c)
    k0 = -a_n[-1]
    w = [float(s) ** 2 for s in std]

    def slope_of_J(s: float) -> float:
        return (-2 * (k0 * D) ** 2 / (k0 + s) ** 3
                + 2 * sum((s * t - a) * t * wj for t, a, wj in zip(t_n, a_n, w)))

    lo, hi = 0.0, 1.0
    while slope_of_J(hi) < 0:
        hi *= 2
        if hi > 1e300:
            return math.inf
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if slope_of_J(mid) < 0 else (lo, mid)
    return hi

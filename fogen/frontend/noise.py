"""The sensor section of a spec, `simulation.noise` (docs/method.md#measurement-noise).

    simulation:
      noise:
        std: 1e-3          # white Gaussian noise on the measured x: one std per state, or one for all (>= 0)
        seed: 0            # optional (default 0): the same seed gives the same noise, bit for bit
        quantum: 1e-4      # optional: a quantiser of this step (> 0) after the noise

What the controller's step sees is quantum * floor((x + noise) / quantum + 1/2); the plant is
never touched. Read by the spec reader (fogen.frontend.reader_simulation,
reader_modifications, reader).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import sympy as sp

from fogen.frontend.schema import AUTO_LAYER_DIGITS, DesignSpec, NoiseSpec, SimulationSpec, _NOISE_OPTIONAL, round_up

MAX_SEED = 2**63 - 1


def read_noise(reader, value: Any, n: int) -> NoiseSpec:
    """simulation.noise through `reader` (a fogen.frontend.reader._Reader: its messages and lines)."""
    path = "simulation.noise"
    sec = reader.mapping(value, path, (), _NOISE_OPTIONAL)
    if "std" not in sec and "quantum" not in sec:
        reader.fail(path, "give std (white noise on the measured x) and/or quantum (the quantiser's step)")
    std: tuple[sp.Rational, ...] = (sp.Integer(0),) * n
    if "std" in sec:
        raw = sec["std"]
        if isinstance(raw, list):
            std = reader.numbers(raw, f"{path}.std", f"one std per state x_1..x_{n}", n)
            where = [f"{path}.std[{k}]" for k in range(n)]
        else:
            std = (reader.number(raw, f"{path}.std"),) * n
            where = [f"{path}.std"] * n
        for s, at in zip(std, where):
            if s < 0:
                reader.fail(at, f"a noise std must be >= 0, got {_text(sec['std'], at)}")
    seed = 0
    if "seed" in sec:
        number = reader.number(sec["seed"], f"{path}.seed")
        if not (number.is_integer and 0 <= number <= MAX_SEED):
            reader.fail(f"{path}.seed", f"the seed must be an integer in 0..2^63-1, got {sec['seed'].text}")
        seed = int(number)
    quantum = None
    if "quantum" in sec:
        quantum = reader.positive(sec["quantum"], f"{path}.quantum", "the quantiser's step quantum")
    return NoiseSpec(std=tuple(std), seed=seed, quantum=quantum)


def _text(value: Any, path: str) -> str:
    """The YAML text of the value at `path` (a scalar, or the entry of a list)."""
    if isinstance(value, list):
        return value[int(path.rsplit("[", 1)[1].rstrip("]"))].text
    return value.text


# --- the design rules that read the noise (docs/method.md#noise-aware-boundary-layer, #dead-zone) ---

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


def noise_std(simulation: SimulationSpec | None) -> tuple[float, ...] | None:
    """The measurement noise's std per state, None without noise (no section, or every std 0)."""
    noise = None if simulation is None else simulation.noise
    if noise is None or not any(s > 0 for s in noise.std):
        return None
    return tuple(float(s) for s in noise.std)


def noise_dead_zone(reader, design: DesignSpec, simulation: SimulationSpec | None) -> DesignSpec:
    """Resolve dead_zone: auto: the zone |z_n| <= DEAD_ZONE_SIGMAS sigma_zn (noise_on_zn), rounded up
    to AUTO_LAYER_DIGITS digits (docs/method.md#dead-zone)."""
    if design.dead_zone != "auto":
        return design
    std = noise_std(simulation)
    if std is None:
        reader.fail("design.dead_zone", "dead_zone: auto sizes the zone from the measurement noise: give "
                                        "simulation.noise.std (> 0), or dead_zone: true (the boundary layer's width)")
    width = round_up(DEAD_ZONE_SIGMAS * noise_on_zn(design.c, std), AUTO_LAYER_DIGITS)
    return dataclasses.replace(design, dead_zone=True, dead_zone_width=width)

"""The sensor section of a spec, `simulation.noise` (docs/method.md#measurement-noise).

    simulation:
      noise:
        std: 1e-3          # white Gaussian noise on the measured x: one std per state, or one for all (>= 0)
        seed: 0            # optional (default 0): the same seed gives the same noise, bit for bit
        quantum: 1e-4      # optional: a quantiser of this step (> 0) after the noise

What the controller's step sees is quantum * floor((x + noise) / quantum + 1/2); the plant is
never touched. Read by the spec reader (fogen.frontend.reader_simulation); the design rules
that read the noise are the modifications' (fogen.design.modifications.noise_rules).
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from fogen.frontend.schema import NoiseSpec, SimulationSpec, _NOISE_OPTIONAL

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


def noise_std(simulation: SimulationSpec | None) -> tuple[float, ...] | None:
    """The measurement noise's std per state, None without noise (no section, or every std 0)."""
    noise = None if simulation is None else simulation.noise
    if noise is None or not any(s > 0 for s in noise.std):
        return None
    return tuple(float(s) for s in noise.std)

"""The simulated sensor (docs/method.md#measurement-noise): what the controller's step sees.

The sampled driver adds noise[k] to the plant state x(k h) and rounds the sum to the nearest
multiple of the quantum (`<name>_smp_measure` in the emitted C) before `<name>_step` sees
it; the plant integrates the true x. The noise is drawn here, once per run, from the spec's
seed: noise[k, i] = std_i N_ki with N the standard normals of numpy's PCG64 generator in
row order, so sample k gets the same noise whatever the horizon and however the run is cut
into calls (same seed, same numpy: the same run, bit for bit).
"""

from __future__ import annotations

import numpy as np

from fogen.core.errors import FogenError
from fogen.design.model import SimulationModel
from fogen.frontend.schema import NoiseSpec


def measurement_noise(sim: SimulationModel, samples: int, n: int, dtype=np.float64) -> np.ndarray | None:
    """noise[k, i], k = 0..samples-1 (sample k at t = k h), added to x_i as the step sees it;
    None without noise (no simulation.noise, or every std 0)."""
    noise = sim.noise
    if noise is None or not any(s > 0 for s in noise.std):
        return None
    std = np.array([float(s) for s in noise.std])
    normals = np.random.Generator(np.random.PCG64(noise.seed)).standard_normal((samples, n))
    return np.ascontiguousarray(normals * std, dtype=dtype)


def quantum(sim: SimulationModel) -> float:
    """The quantiser's step, 0 for none."""
    return 0.0 if sim.noise is None or sim.noise.quantum is None else float(sim.noise.quantum)


def describe(sim: SimulationModel) -> dict | None:
    """The sensor as the sidecar JSON records it: std per state, seed, quantum; None for a perfect one."""
    noise = sim.noise
    if noise is None or not noise.active:
        return None
    return {"std": [float(s) for s in noise.std], "seed": noise.seed,
            "quantum": None if noise.quantum is None else float(noise.quantum)}


def check_mode(noise: NoiseSpec | None, mode: str, solver: str, where: str) -> None:
    """Measurement noise needs the sampled mode: FogenError (one line, at `where`) otherwise.
    The joint mode integrates the continuous-time loop, which has no samples: white noise on
    a continuous measurement has infinite variance, and noise drawn per integrator node would
    depend on the integrator's step, i.e. model nothing."""
    if noise is None or not noise.active or (mode == "sampled" and solver == "pece"):
        return
    raise FogenError(f"{where}: simulation.noise: measurement noise and quantisation act on the samples of the "
                     f"sampled mode; the {mode} mode ({solver}) integrates the continuous-time loop, where white "
                     "noise has no finite-variance meaning: run it in mode sampled, or without simulation.noise")

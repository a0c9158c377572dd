"""simulate(..., mode="sampled", samples_only=True): the rows are exactly the full log's
sample nodes t = k h (and the node where a diverging run stopped)."""

from __future__ import annotations

import numpy as np
import sympy as sp

import fogen
from fogen.frontend.spec import load_spec, simulation_overrides
from fogen.simulation.simulate import simulate
from support.helpers import ROOT


def test_samples_only_keeps_the_sample_rows_of_the_full_log():
    # the paper's design sampled at h = 0.01 diverges at t = 86.7 s (mid-interval stop included)
    spec = simulation_overrides(load_spec(ROOT / "examples" / "paper_second_order_tracking.yaml"),
                                t_end=sp.Integer(100))
    b = fogen.build(spec)
    full = simulate(b.derivation, b.code, mode="sampled", progress=False)
    kept = simulate(b.derivation, b.code, mode="sampled", progress=False, samples_only=True)
    S = full.substeps
    assert full.stopped and kept.stopped == full.stopped
    on_samples = full.data[::S]
    n = len(on_samples)
    np.testing.assert_array_equal(kept.data[:n], on_samples)
    np.testing.assert_array_equal(kept.data[-1], full.data[-1])
    assert len(kept.data) in (n, n + 1)
    np.testing.assert_array_equal(kept.status[:n], full.status[::S])

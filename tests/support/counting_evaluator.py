"""An Evaluator whose rows say which process ran them and how many controller builds that
process holds (tests/test_sweep.py: a gain sweep needs one build per worker)."""

from __future__ import annotations

import dataclasses
import os

from fogen.sweep.evaluate import Evaluator, build_count


class CountingEvaluator(Evaluator):
    def run(self, case):
        row = super().run(case)
        return dataclasses.replace(row, message=f"pid {os.getpid()} builds {build_count()}")

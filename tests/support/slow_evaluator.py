"""An Evaluator that sleeps before each run, so that a test can kill a Dask worker
while it is certainly in the middle of a task (the rows are those of Evaluator)."""

from __future__ import annotations

import time

from fogen.sweep.evaluate import Evaluator


class SlowEvaluator(Evaluator):
    delay = 0.25      # s before each run

    def run(self, case):
        time.sleep(self.delay)
        return super().run(case)

"""`fogen tune` of Example 1's deployable design (examples/paper_second_order_sampled.yaml,
design.preset: sampled) over the bundled space (examples/paper_second_order_space.yaml: c, Gamma,
lambda, eta, D_max; eps_inf follows by the auto rule), then the tuned gains against the
example's own gains on a FRESH held-back sweep: --holdout theta/x0 samples drawn (LHS) with
another seed from the same ranges as the space's robustness sweep, so none is a sample the
tuner scored. Reported for both gain sets, on the held-back samples, at the space's horizon and
at the example's 40 s: the objective J of the space (mean over samples), and its parts.

Timing and optimisation results only: nothing is asserted (the one check: the held-back cases
share no case with the tuning samples).

Run: python benchmarks/bench_tune.py [--trials 200] [--holdout 100] [--workers 2] [-o DIR] [--smoke]

--smoke: 2 trials, 2 held-back samples, 1 worker (the tests run it).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fogen.sweep.worker_init import one_thread_per_worker  # noqa: E402

one_thread_per_worker()

from fogen.frontend.spec import load_spec  # noqa: E402
from fogen.sweep.cases import Case  # noqa: E402
from fogen.sweep.config import load_space  # noqa: E402
from fogen.sweep.evaluate import Evaluator  # noqa: E402
from fogen.sweep.executors import PoolExecutor  # noqa: E402
from fogen.sweep.sampling import sample  # noqa: E402
from fogen.sweep.tune import TUNE_METRICS, run_tune, sample_score, trial_score  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "examples" / "paper_second_order_sampled.yaml"
SPACE = ROOT / "examples" / "paper_second_order_space.yaml"
HOLDOUT_SEED = 20240901


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} / {five:.2f} / {fifteen:.2f}"


def example_gains(space) -> dict[str, float]:
    """The example's values of the searched quantities (c[i], Gamma[i] = value * I, lambda[i], eta, D_max)."""
    d = load_spec(SPEC).design
    out = {}
    for p in space.search:
        kind, idx = p.quantity.kind, p.quantity.index
        value = {"c": lambda: d.c[idx[0]], "lambda": lambda: d.lam[idx[0]], "eta": lambda: d.eta, "a": lambda: d.a,
                 "D_max": lambda: d.D_max, "Gamma": lambda: d.Gamma[idx[0]][0, 0]}[kind]()
        out[p.name] = float(value)
    return out


def evaluate(executor, ev, space, samples, gains) -> dict:
    cases = [Case.of({**s, **gains}) for s in samples]
    by_hash = {r.case_hash: r for r in executor.imap(ev, cases, 4)}
    rows = [by_hash[c.hash] for c in cases]
    ok = [r for r in rows if r.status == "ok"]
    mean = lambda name: statistics.fmean(r.metric(name) for r in ok) if ok else math.nan   # noqa: E731
    return {"J": trial_score(rows, space), "J_max": max(sample_score(r, space) for r in rows),
            "diverged": len(rows) - len(ok), "z1": mean("z1_last_quarter"), "tv": mean("tv_u_rate"),
            "sup_u": mean("sup_u")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--holdout", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--output", help="study folder (default: a temporary one)")
    ap.add_argument("--smoke", action="store_true", help="2 trials, 2 held-back samples, 1 worker (the tests run this)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.trials, args.holdout, args.workers = 2, 2, 1
    spec = load_spec(SPEC)
    space = load_space(SPACE, spec)
    tuned_on = space.robustness.cases()
    p = space.robustness
    holdout = sample(p.names, [q.domain for q in p.parameters], "lhs", args.holdout, HOLDOUT_SEED)
    assert not {Case.of(s).hash for s in holdout} & {Case.of(s).hash for s in tuned_on}
    print(f"{SPEC.name} over {SPACE.name}: {len(space.search)} gains, {len(tuned_on)} robustness samples per "
          f"trial (seed {p.seed}), t_end {space.t_end:g} s, mode {space.mode}; {load()}")
    out = Path(args.output) if args.output else Path(tempfile.mkdtemp(prefix="fogen-bench-tune-")) / "study"
    with PoolExecutor(args.workers) as ex:
        t0 = time.perf_counter()
        outcome = run_tune(SPEC, space, args.trials, out, ex, plots=False, progress=False)
        wall = time.perf_counter() - t0
        print(f"tune: {outcome.trials} trials ({outcome.run_now} run now) on pool({args.workers}) in {wall:.1f} s "
              f"({wall / max(1, outcome.run_now):.2f} s per trial of {len(tuned_on)} runs); {load()}")
        print(f"  best #{outcome.best_trial}: objective {outcome.best_value:.5g}")
        print("  " + ", ".join(f"{k} = {v:g}" for k, v in outcome.best_params.items()))
        paper = example_gains(space)
        ev_tune = Evaluator(SPEC, t_end=space.t_end, metrics=TUNE_METRICS, mode=space.mode)
        on_tuned = evaluate(ex, ev_tune, space, tuned_on, paper)
        print(f"  the example's gains ({', '.join(f'{k} = {v:g}' for k, v in paper.items())}) on the same "
              f"{len(tuned_on)} samples: objective {on_tuned['J']:.5g}")
        for t_end in (space.t_end, 40.0):
            ev = Evaluator(SPEC, t_end=t_end, metrics=TUNE_METRICS, mode=space.mode)
            print(f"\nheld-back sweep: {len(holdout)} fresh theta/x0 samples (LHS seed {HOLDOUT_SEED}), t_end {t_end:g} s")
            print(f"  {'gains':>8} {'J (mean)':>10} {'J (max)':>9} {'diverged':>8} {'z1 last q.':>11} "
                  f"{'TV(u)/s':>8} {'sup|u|':>8}")
            for label, gains in (("example", paper), ("tuned", outcome.best_params)):
                r = evaluate(ex, ev, space, holdout, gains)
                print(f"  {label:>8} {r['J']:10.5g} {r['J_max']:9.4g} {r['diverged']:8d} {r['z1']:11.4g} "
                      f"{r['tv']:8.4g} {r['sup_u']:8.4g}")
    if args.smoke and not args.output:
        shutil.rmtree(out.parent)
        print(f"\n{load()}")
    else:
        print(f"\n{load()}; study in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

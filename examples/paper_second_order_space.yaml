# Gain tuning of Example 1 (examples/paper_second_order_tracking.yaml):
#   fogen tune examples/paper_second_order_tracking.yaml --space examples/paper_second_order_space.yaml \
#       --trials 40 -o out/tune
# Schema (full text: the docstring of fogen/sweep/config.py):
#   seed          optuna TPE seed (trial k uses sha256(seed, k)): same seed, same trials
#   t_end         horizon [s] of every run (default: the spec's)
#   search        design quantity -> {low, high[, log: true]} | {choices: [...]}
#                 (c[i], Gamma[i] (= value * I), lambda[i], eta, a, h)
#   robustness    the sweep every trial is scored on, same samples for every trial:
#                 sampling, N, seed, parameters as in a SWEEP.yaml
#   objective     per sample: tracking * z1_last_quarter + tv_u * tv_u_rate, or `divergence`
#                 if the run diverged; aggregate: mean | max over the samples
# Output in -o DIR: best.yaml (a spec `fogen build` accepts), study.db (SQLite; rerun with a
# larger --trials to continue), trials.csv, history.png, importances.png.
seed: 1
t_end: 20
search:
  c[0]: {low: 5, high: 60, log: true}
  c[1]: {low: 0.2, high: 10, log: true}
  eta: {low: 0.5, high: 16, log: true}
  lambda[0]: {low: 0.5, high: 8, log: true}
  a: {low: 0.1, high: 2, log: true}
robustness:
  sampling: lhs
  N: 8
  seed: 3
  parameters:
    theta[0][0]: {distribution: uniform, low: 0.5, high: 1.5}
    theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}
    x0[0]: {distribution: uniform, low: 0.2, high: 0.8}
objective:
  tracking: 1.0         # weight on max |z1| over the last quarter (~0.02 for the paper's gains)
  tv_u: 1.0e-5          # weight on TV(u)/s over the last quarter (~3400 for the paper's gains)
  divergence: 10        # a diverged sample scores this
  aggregate: mean

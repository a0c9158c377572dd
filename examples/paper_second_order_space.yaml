# Gain tuning of Example 1 with the deployable (sampled) design
# (examples/paper_second_order_sampled.yaml: design.preset: sampled):
#   fogen tune examples/paper_second_order_sampled.yaml --space examples/paper_second_order_space.yaml \
#       --trials 40 -o out/tune
# Schema (full text: the docstring of fogen/sweep/config.py):
#   seed          optuna TPE seed (trial k uses sha256(seed, k)): same seed, same trials
#   t_end         horizon [s] of every run (default: the spec's)
#   mode          sampled (default: the shipped <name>_step, u held) | joint
#   search        design quantity -> {low, high[, log: true]} | {choices: [...]}
#                 (c[i], Gamma[i] (= value * I), lambda[i], eta, a, D_max, h)
#   robustness    the sweep every trial is scored on, same samples for every trial:
#                 sampling, N, seed, parameters as in a SWEEP.yaml
#   objective     per sample: tracking * z1_last_quarter + tv_u * tv_u_rate + sup_u * sup_u,
#                 or `divergence` if the run diverged (or the reader refused the trial's gains);
#                 aggregate: mean | max over the samples
# Every trial runs on one runtime-gain build (docs/method.md#runtime-gains): no rebuild per trial.
# eps_inf is not searched: boundary_layer: auto recomputes it for every trial from the trial's
# D_max, h and k0 = c_1 + c_2 (eps_inf = D_max h^alpha / (lambda*/2 - k0 h^alpha)), which keeps the
# sampled loop's fast mode at (k0 + D_max/eps_inf) h^alpha = lambda*/2, inside its stability region
# (docs/method.md#boundary-layer); a trial with k0 h^alpha >= lambda*/2 (k0 > 73.9 at h = 0.01)
# has no such eps_inf and scores `divergence`. The ranges keep k0 <= 60.
# Output in -o DIR: best.yaml (a spec `fogen build` accepts), study.db (SQLite; rerun with a
# larger --trials to continue), trials.csv, history.png, importances.png.
seed: 1
t_end: 20
mode: sampled
search:
  c[0]: {low: 5, high: 50, log: true}        # the example's 30
  c[1]: {low: 0.2, high: 10, log: true}      # 1
  Gamma[0]: {low: 0.2, high: 20, log: true}  # Gamma_1 = value * I; the example's 2
  Gamma[1]: {low: 0.2, high: 20, log: true}  # Gamma_2 = value * I; 2
  lambda[0]: {low: 0.2, high: 20, log: true} # 2
  eta: {low: 0.5, high: 20, log: true}       # 4
  D_max: {low: 4, high: 40, log: true}       # 20; above the disturbance bound 3.41 (projection argument)
robustness:
  sampling: lhs
  N: 8
  seed: 3
  parameters:
    theta[0][0]: {distribution: uniform, low: 0.5, high: 1.5}
    theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}
    x0[0]: {distribution: uniform, low: 0.2, high: 0.8}
    x0[1]: {distribution: uniform, low: -0.8, high: -0.2}
objective:
  tracking: 1.0         # weight on max |z1| over the last quarter (0.017 at the example's gains)
  tv_u: 0.01            # weight on TV(u)/s over the last quarter (1.2 at the example's gains)
  sup_u: 0.001          # weight on max |u| over the run (7.1 at the example's gains)
  divergence: 10        # a diverged (or refused) sample scores this
  aggregate: mean

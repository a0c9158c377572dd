# Robustness sweep of Example 1 with the deployable (sampled) design
# (examples/paper_second_order_sampled.yaml: design.preset: sampled, what ships):
#   fogen sweep examples/paper_second_order_sampled.yaml --over examples/paper_second_order_sweep.yaml -o out/sweep
# Schema (full text: the docstring of fogen/sweep/config.py):
#   sampling      grid | random | lhs (Latin hypercube)
#   N             number of cases (random, lhs; a grid's size is the product of its axes)
#   seed          integer >= 0: the same seed gives the same cases on every machine
#   t_end         horizon [s] of every run (default: the spec's simulation.t_end)
#   mode          sampled (default: the shipped <name>_step, u held between samples) | joint
#   metrics       any of z1_last_quarter, tv_u_rate, sup_u, sup_est, diverged_at, chatter_onset
#                 (default all; diverged_at is always recorded)
#   chatter       chatter_onset = first t >= after at which TV(u) over the last `window` s / window > threshold
#   parameters    quantity -> a list of values | {grid: {low, high, num[, spacing: log]}}
#                 | {distribution: uniform | loguniform, low, high} | {distribution: normal, mean, sd}
#     quantities (0-based indices): theta[i][k], x0[i], est0.theta_v[i][k], est0.rho[i], est0.D,
#     d_scale (d -> d_scale * d), and the design quantities c[i], Gamma[i] (= value * I),
#     lambda[i], eta, a, D_max (gains: set at run time on one build, docs/method.md#runtime-gains;
#     eps_inf of boundary_layer: auto follows c and D_max) and h (one build per value)
sampling: lhs
N: 64
seed: 1
t_end: 40
mode: sampled
metrics: [z1_last_quarter, tv_u_rate, sup_u, sup_est, diverged_at, chatter_onset]
chatter:
  threshold: 100        # per second: u switching by 1 at every step of h = 0.01
  window: 1.0           # s
  after: 0              # s
parameters:
  theta[0][0]: {distribution: uniform, low: 0.5, high: 1.5}     # the paper's theta_1 = 1, +-50 %
  theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}     # the paper's theta_2 = 1, +-50 %
  x0[0]: {distribution: normal, mean: 0.5, sd: 0.2}             # around the example's x1(0) = 0.5
  x0[1]: {distribution: normal, mean: -0.5, sd: 0.2}            # around the example's x2(0) = -0.5
  est0.D: [0, 1, 2]                                             # D_hat(0), inside [0, D_max]
  d_scale: {distribution: uniform, low: 0.5, high: 2}           # disturbance amplitude (|d| <= 6.8 < D_max)

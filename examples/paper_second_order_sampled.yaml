# Example 1 of the paper, tracking run r = sin(0.5 t), with the deployable modifications for a
# sampled controller (preset: sampled; docs/method.md#deployable-modifications). NOT the paper's
# design: the paper's eps(t) = exp(-a t) makes the sampled loop chatter within seconds and
# diverge within minutes (docs/method.md#chattering); this spec bounds the loop gain instead.
#   D^a x1 = x2 + phi_1(x1) theta_1
#   D^a x2 = u + phi_2(x1, x2) theta_2 + d(t),   y = x1
name: paper_second_order_sampled
alpha: 0.95                       # the paper's fractional order
phi:
  - ["-0.4*x1**2"]                # the paper's phi_1
  - ["-0.1*x2 + (x2 - 0.5*x1**2)/(1 + x1**4)"]   # the paper's phi_2
g: "1"                            # the paper's input gain (u enters with gain 1)
design:
  c: [30, 1]                      # the paper's c_1, c_2
  Gamma: [2, 2]                   # the paper's Gamma_1 = Gamma_2 = 2 I
  lambda: [2]                     # the paper's lambda_1
  eta: 4                          # the paper's eta
  a: 1                            # as in paper_second_order_tracking.yaml; with the boundary layer a only
                                  # shapes the first second (eps = max(exp(-t), eps_inf))
  preset: sampled                 # boundary_layer: adaptive (eps_inf from h, alpha, D_max and c), the D_max
                                  # projection of D_hat and the region guard (docs/method.md#presets)
  D_max: 20                       # our choice: above the disturbance bound the projection argument needs
                                  # (|d| <= sqrt(2) + 2 = 3.41); the layer rule fixes the slope D_max/eps_inf
                                  # of the robust term at z2 = 0 (42.8 here), so D_max only sets the level the
                                  # robust term saturates at: 20 gave the best transient of 5, 10, 20 (sup|u|
                                  # 7.1 vs 10.2 at 5) and the same steady state (docs/method.md#presets)
                                  # => eps_inf = 0.467, (c1 + c2 + D_max/eps_inf) h^a = 0.93 = lambda*/2
simulation:
  theta: [[1], [1]]               # the paper's theta_1 = theta_2 = 1
  d: "sin(t) + cos(t) + 2*U(t - 15)"   # the paper's disturbance (U: unit step, jump at t = 15 s)
  r: "sin(0.5*t)"                # the paper's reference for the comparison runs
  x0: [0.5, -0.5]                 # as in paper_second_order_tracking.yaml
  t_end: 40                       # as in paper_second_order_tracking.yaml
  h: 0.01                         # as in paper_second_order_tracking.yaml; also the controller's sampling
                                  # period, from which the boundary layer derives eps_inf
  initial_estimates:              # zero, as in paper_second_order_tracking.yaml (inside [0, D_max])
    theta_v: [[0], [0, 0]]
    rho: [0]
    D: 0

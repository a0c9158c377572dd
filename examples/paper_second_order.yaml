# Example 1 of the paper (section "A Second-order Example"), stabilisation run (r = 0).
#   D^a x1 = x2 + phi_1(x1) theta_1
#   D^a x2 = u + phi_2(x1, x2) theta_2 + d(t),   y = x1
name: paper_second_order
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
  a: 1                            # not given by the paper; our choice because epsilon = exp(-t) decays on the
                                  # time scale of the run (eps ~ 2e-9 at t = 20) without underflowing
simulation:
  theta: [[1], [1]]               # the paper's theta_1 = theta_2 = 1
  d: "sin(t) + cos(t) + 2*U(t - 15)"   # the paper's disturbance (U: unit step, jump at t = 15 s)
  r: "0"                          # the paper's stabilisation run
  x0: [0.5, -0.5]                 # not given by the paper; our choice because it is a small nonzero
                                  # state of mixed sign, so the transient of z_1 and z_2 is visible
  t_end: 40                       # not given by the paper; our choice because it covers the step in d at
                                  # t = 15 s and the settling afterwards
  h: 0.01                         # not given by the paper; our choice because it resolves the fastest
                                  # closed-loop mode (c_1 = 30) with a few steps per time constant
  initial_estimates:              # not given by the paper; our choice because zero is the neutral guess
    theta_v: [[0], [0, 0]]
    rho: [0]
    D: 0

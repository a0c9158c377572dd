# Example 2 of the paper (section "An Example of Third-order System"): the fractional Chua-Hartley
# system in strict-feedback form, chaotic without control at this order; stabilisation (r = 0).
#   D^a x1 = x2 + phi_1(x1) theta_1
#   D^a x2 = x3 + phi_2(x1, x2) theta_2
#   D^a x3 = u + phi_3(x) theta_3 + d(t),   y = x1
name: chua_hartley
alpha: 0.98                       # the paper's fractional order
phi:
  - ["10/7*(x1 - x1**3)"]         # the paper's phi_1
  - ["10*x1 - x2"]                # the paper's phi_2
  - ["-100/7*x2"]                 # the paper's phi_3
g: "1"                            # the paper's input gain
design:
  c: [2, 2, 2]                    # the paper's c_i = 2
  Gamma: [0.1, 0.1, 0.1]          # the paper's Gamma_i = 0.1 I
  lambda: [1, 1]                  # the paper's lambda_i = 1
  eta: 0.1                        # the paper's eta
  a: 1                            # not given by the paper; our choice because epsilon = exp(-t) decays on the
                                  # time scale of the run without underflowing
region:                           # our choice: the box the design is checked for (docs/method.md#operating-region);
  x: [[-3, 3], [-3, 3], [-3, 3]]  # it holds the paper's initial state x(0) = (0.8, -2, 1)
simulation:
  theta: [[1], [1], [1]]          # the paper's theta_i = 1
  d: "0.5*sin(2*t) + 3*U(t - 10)" # the paper's disturbance (U: unit step, jump at t = 10 s)
  r: "0"                          # the paper's stabilisation run
  x0: [0.8, -2, 1]                # the paper's initial state
  t_end: 30                       # not given by the paper; our choice because it covers the step in d at
                                  # t = 10 s and the settling afterwards
  h: 0.01                         # not given by the paper; our choice because it resolves the closed-loop
                                  # modes (c_i = 2) with many steps per time constant
  # initial_estimates omitted: not given by the paper; our choice is the default, all zero

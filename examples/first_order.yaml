# n = 1: the paper's formulas with z_0 = 0 and no rho_hat (docs/method.md#first-order-plants).
# A fractional relaxation plant with an unknown cubic term and an unknown gain on sin.
name: first_order
alpha: 0.7
phi:
  - ["x1**3", "sin(x1)"]          # p_1 = 2
g: "2"
design:
  c: [3]
  Gamma: [[[1, 0.2], [0.2, 0.5]]] # a full symmetric positive-definite 2 x 2 matrix
  eta: 1
  a: 0.5
simulation:
  theta: [[-0.5, 1]]
  d: "0.3*sin(3*t)"
  r: "0.5*sin(t)"
  x0: [1]
  t_end: 20
  h: 0.01

# n = 4 with vector regressors of different sizes (p = 2, 2, 1, 3) and a
# state-dependent input gain that never vanishes.
name: fourth_order_vector
alpha: 0.85
phi:
  - ["x1", "sin(x1)"]
  - ["x1*x2", "cos(x2) - 1"]
  - ["x3**2/(1 + x1**2)"]
  - ["x4*x1", "tanh(x3)", "1"]
g: "2 + cos(x1)"
design:
  c: [2, 2, 2, 2]
  Gamma: [1, [1, 2, 1, 1], 0.5, 0.5]   # scalar, diagonal list, scalars (q = 2, 4, 5, 8)
  lambda: [1, 1, 1]
  eta: 0.5
  a: 1
simulation:
  theta: [[1, -1], [0.5, 1], [1], [0.2, 1, 0.1]]
  d: "0.2*cos(t)"
  r: "0"
  x0: [0.2, 0, 0, 0]
  t_end: 10
  h: 0.005

# n = 2 with a non-constant input gain g(x) = 1 + x1^2 (>= 1: never vanishes).
name: nonconstant_gain
alpha: 0.9
phi:
  - ["x1**2"]
  - ["x1*x2", "sin(x2)"]
g: "1 + x1**2"
design:
  c: [5, 2]
  Gamma: [1, 1]
  lambda: [1]
  eta: 1
  a: 1
simulation:
  theta: [[0.5], [1, -1]]
  d: "0.5*sin(2*t)"
  r: "sin(0.5*t)"
  x0: [0.5, 0]
  t_end: 20
  h: 0.01

# Fig. 9a (and 9b, its final curve) of Sevcovic & Yazaki (2011): loss of convexity.
# beta = k + F(x, nu) with the force of Nakamura et al.
#   F = -2 p q sin(q (4 x1^2 + x2^2)) (-4 x1 sin nu + x2 cos nu),  p = 1.25, q = 3,
# starting from the unit circle: the convex circle becomes non-convex and settles on a
# stationary curve. Caption: N = 120, eps = 0.5, kappa1 = 100, kappa2 = 0,
# tau = tau-hat = 0.001, delta = 1e-5 (stationarity).
name: fig9a-nakamura-ellipse
curve:
  type: circle
  radius: 1                 # the unit circle
  points: 120               # N
  placement: uniform
velocity:
  law: position             # beta = k + F(x, nu)
  force: nakamura-ellipse   # the first force of Fig. 9 (flow/laws.py, FORCES)
  p: 1.25
  q: 3.0
tangential:
  kind: curvature-adjusted
  shape: smoothed
  epsilon: 0.5              # eps
  kappa1: 100
  kappa2: 0
time:
  step: 0.001               # tau
  stop_stationary: 1.0e-5   # delta: stop when |A/A_prev - 1| and |L/L_prev - 1| < delta
  end: 50                   # safety cap, far beyond the stationary time
output:
  every_steps: 1            # tau-hat = tau: every step is a snapshot (see README.md)

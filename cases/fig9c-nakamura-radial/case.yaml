# Fig. 9c (and 9d, its final curve) of Sevcovic & Yazaki (2011): loss of convexity.
# beta = k + F(x, nu) with the radial force of Nakamura et al.
#   F = 2 p q pi cos(q pi |x|^2) x . n,  p = 1.956, q = 1.15,
# starting from an ellipse with axes ratio 1 : 2 (semi-axes 1 and 2, see README.md):
# the convex ellipse becomes non-convex and settles on a stationary curve.
# Caption: N = 120, eps = 0.5, kappa1 = 100, kappa2 = 0, tau = tau-hat = 0.001,
# delta = 1e-5 (stationarity).
name: fig9c-nakamura-radial
curve:
  type: ellipse
  a: 1.0                    # semi-axis along x1
  b: 2.0                    # semi-axis along x2: axes ratio 1 : 2
  points: 120               # N
  placement: uniform
velocity:
  law: position             # beta = k + F(x, nu)
  force: nakamura-radial    # the second force of Fig. 9 (flow/laws.py, FORCES)
  p: 1.956
  q: 1.15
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

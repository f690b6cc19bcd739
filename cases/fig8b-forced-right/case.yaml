# Fig. 8b of Sevcovic & Yazaki (2011): forced anisotropic flow beta = w(nu) k + F(nu),
# w = 1 - 0.7 cos(6 nu), F = sin(nu), from the right initial curve of Fig. 3 (Chou-Zhu:
# the curve becomes convex and its magnified shape tends to the Wulff shape of
# sigma(nu) = 1 + (0.7/35) cos(6 nu), w = sigma + sigma''). Caption: N = 100, eps = 0.1,
# kappa1 = kappa2 = 100, tau = 0.1 N^-2, delta = 10 tau, tau-hat = 0.001.
name: fig8b-forced-right
curve:
  type: fig3-right
  points: 100               # N
  placement: uniform        # x_i = x(i/N)
velocity:
  law: forced               # beta = w(nu) k + F(nu); nu is the tangent angle
  w: 1 - 0.7*cos(6*nu)
  F: sin(nu)
tangential:
  kind: curvature-adjusted
  shape: smoothed           # phi(k) = 1 - eps + eps sqrt(1 - eps + eps k^2)
  epsilon: 0.1              # eps
  kappa1: 100               # omega = kappa1 + kappa2 <k beta>
  kappa2: 100
time:
  step: 0.1 * N**-2         # tau = 0.1 N^-2
  stop_area_ratio: 10 * tau # delta = 10 tau: stop at the first t with A(t)/A(0) < delta
output:
  every: 0.001              # tau-hat: a snapshot every 0.001 of simulation time

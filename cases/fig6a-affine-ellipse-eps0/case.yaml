# Fig. 6a of Sevcovic & Yazaki (2011): the 3:1 ellipse under the affine scale space
# beta = k^(1/3) is a self-similar solution: it shrinks homothetically to a point at
# T = (3/4) (ab)^(2/3) = 1.5601. Panel a uses eps = 0 of the smoothed shape function
# (a-d: eps = 0, 0.1, 0.5, 0.9): larger eps moves grid points to the ends of the major axis.
# Caption: N = 128, kappa1 = kappa2 = 100, tau = 0.1 N^-2, delta = 10 tau, tau-hat = 0.001.
name: fig6a-affine-ellipse-eps0
curve:
  type: ellipse
  a: 3                      # x(u) = (3 cos 2 pi u, sin 2 pi u)
  b: 1
  points: 128               # N
  placement: uniform        # x_i = x(i/N)
velocity:
  law: affine               # beta = k^(1/3)
  epsilon: 0.001            # regularization of |k|^(-2/3) (Remark 1); inactive here, k >= 1/9
tangential:
  kind: curvature-adjusted
  shape: smoothed           # phi(k) = 1 - eps + eps sqrt(1 - eps + eps k^2)
  epsilon: 0              # eps
  kappa1: 100
  kappa2: 100
time:
  step: 0.1 * N**-2         # tau = 0.1 N^-2
  stop_area_ratio: 10 * tau # delta = 10 tau
output:
  every: 0.001              # tau-hat

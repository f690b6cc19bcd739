# Fig. 7a of Sevcovic & Yazaki (2011): weighted curvature flow beta = w(nu) k with
# w(nu) = 1 - (7/9) cos(3 nu), from the left initial curve of Fig. 3. The curve
# shrinks to a point; its magnified shape tends to a self-similar shrinking solution
# with the 3-fold symmetry of w (Yagisita). Caption: N = 100, eps = 0.1,
# kappa1 = kappa2 = 100, tau = 0.1 N^-2, delta = 10 tau, tau-hat = 0.001.
name: fig7a-anisotropic3-left
curve:
  type: fig3-left
  points: 100               # N
  placement: uniform        # x_i = x(i/N)
velocity:
  law: anisotropic          # beta = w(nu) k; nu is the tangent angle
  w: 1 - (7/9)*cos(3*nu)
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

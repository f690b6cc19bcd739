# Tables 2-5 of Sevcovic & Yazaki (2011): the affine flow beta = k^(1/3) of the 3:1 ellipse,
# whose exact solution is the self-similar ellipse eta(t) z(u), eta = (1 - 4/3 (ab)^(-2/3) t)^(3/4).
# The study (study.yaml) sweeps curve.points and tangential.epsilon.
name: table2-5-eoc-affine
curve:
  type: ellipse
  a: 3
  b: 1
  points: 64               # swept: 16, 32, 64, 128, 256
  placement: uniform       # x_i = z(i/N): a vertex at (a, 0)
velocity:
  law: affine              # beta = k^(1/3)
tangential:
  kind: curvature-adjusted
  shape: smoothed          # phi(k) = 1 - eps + eps sqrt(1 - eps + eps k^2)
  epsilon: 0.1             # swept: 0, 0.1, 0.5, 0.9
  kappa1: 100
  kappa2: 100
time:
  step: 0.1 * N**-2        # tau = 0.1 N^-2
  end: 1.5                 # t_M = 1.5 < T = 3/4 (ab)^(2/3) = 1.560...

# Fig. 5a of Sevcovic & Yazaki (2011): affine scale space beta = k^(1/3) from the left
# initial curve of Fig. 3. It becomes convex and shrinks to a point with an ellipse as
# asymptotic shape (Sapiro-Tannenbaum). Caption: N = 100, eps = 0.1,
# kappa1 = kappa2 = 100, tau = 0.1 N^-2, delta = 10 tau, tau-hat = 0.001.
name: fig5a-affine-left
curve:
  type: fig3-left
  points: 100               # N
  placement: uniform        # x_i = x(i/N)
velocity:
  law: affine               # beta = k^(1/3), signed cube root
  epsilon: 0.001            # |k|^(-2/3) capped at eps^(-2/3) where k ~ 0 (Remark 1)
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

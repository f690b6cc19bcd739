# Table 6 of Sevcovic & Yazaki (2011): beta = w(nu) k with
# w(nu) = a^2 b^2 / (2T (a^2 sin^2 nu + b^2 cos^2 nu)), a = 3, b = 1, T = 1, under which the
# ellipse shrinks self-similarly as eta(t) = sqrt(1 - t/T) (flow.exact.weighted_ellipse_weight).
# The study (study.yaml) sweeps the seven shape functions.
name: table6-discrepancy
curve:
  type: ellipse
  a: 3
  b: 1
  points: 100              # N = 100
  placement: uniform
velocity:
  law: anisotropic
  w: 4.5 / (9*sin(nu)**2 + 1*cos(nu)**2)   # = weighted_ellipse_weight(3, 1, 1.0)
tangential:
  kind: curvature-adjusted
  shape: smoothed          # swept by the study's variants
  epsilon: 0.1
  kappa1: 100
  kappa2: 100
time:
  step: 0.1 * N**-2        # tau = 0.1 N^-2 = 1e-5
  end: 0.996               # just past the last sample t_199 = 0.995 (extinction at T = 1)

# Fig. 10 of Sevcovic & Yazaki (2011): image segmentation by the geodesic flow
#   beta = gamma(x) k - grad gamma(x) . n,  gamma = f(|grad I|), f(s) = 1 / (1 + s^2),
# on a softly shaded silhouette (image.png, made by make_image.py: the paper's "Venus"
# is not available). The circle of radius 1.5 shrinks onto the outline of the object.
# Caption: N = 100, eps = 0.1, kappa1 = 100, kappa2 = 0, tau-hat = 0.001,
# delta = 1e-5 (stationarity), adaptive time step (5.1) with lambda = 1.
name: fig10-geodesic-image
curve:
  type: circle
  radius: 1.5
  points: 100               # N
  placement: uniform
velocity:
  law: geodesic
  image: image.png          # white object (I = 1) on black, 600 x 600 px
  domain: [-1.5, 1.5, -1.5, 1.5]
  edge: inverse-quadratic   # f(s) = 1 / (1 + s^2)
  smoothing: 0.02           # Gaussian smoothing of I before the gradient (domain units)
  edge_scale: 1.0           # s = |grad I|
tangential:
  kind: curvature-adjusted
  shape: smoothed
  epsilon: 0.1
  kappa1: 100
  kappa2: 0
time:
  step: adaptive            # (5.1)
  lambda: 1
  stop_stationary: 1.0e-5   # delta
  end: 20                   # safety cap
output:
  every: 0.001              # tau-hat

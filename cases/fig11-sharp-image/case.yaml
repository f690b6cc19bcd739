# Fig. 11 of Sevcovic & Yazaki (2011): segmentation of a sharp image by
#   beta = k + F(x),  F = F_max - (F_max - F_min) I(x),  F_max = 30, F_min = -30,
# on a glyph with thin strokes and concave pockets (image.png, made by make_image.py: the
# paper's character "ya" is not available). The circle of radius 2 shrinks at speed ~30
# through the black background and wraps the white glyph, entering every pocket wider
# than about 2 / F_max. Caption: N = 200, eps = 0.1, kappa1 = 100, kappa2 = 0,
# tau-hat = 0.0005, delta = 0.5e-5 (stationarity), adaptive time step (5.1), lambda = 1.
name: fig11-sharp-image
curve:
  type: circle
  radius: 2                 # larger than the image: outside it the border value (black)
  points: 200               # N
  placement: uniform
velocity:
  law: sharp-image
  image: image.png          # white object (I = 1) on black, 600 x 600 px
  domain: [-1.5, 1.5, -1.5, 1.5]
  F_max: 30                 # force on black (background)
  F_min: -30                # force on white (the object)
tangential:
  kind: curvature-adjusted
  shape: smoothed
  epsilon: 0.1
  kappa1: 100
  kappa2: 0
time:
  step: adaptive            # (5.1)
  lambda: 1
  stop_stationary: 0.5e-5   # delta
  end: 20                   # safety cap
output:
  every: 0.0005              # tau-hat

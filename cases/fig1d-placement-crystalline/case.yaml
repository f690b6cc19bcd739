# Fig. 1d of Sevcovic & Yazaki (2011): the crystalline placement of 12 points on the
# 3:1 ellipse: x_i = x(l_i) where the tangent angle of the ellipse is 2 pi i / N + pi / 2,
# i.e. the i-th inward normal is the one of a regular circumscribed N-gon (Section 3).
# It corresponds to eps = 1 (phi = |k|). A static case: one snapshot at t = 0.
name: fig1d-placement-crystalline
curve:
  type: ellipse
  a: 3                      # axes ratio 3 : 1
  b: 1
  points: 12                # N
  placement: crystalline
velocity:
  law: curvature            # irrelevant: nothing moves
time:
  end: 0                    # no evolution, one snapshot at t = 0

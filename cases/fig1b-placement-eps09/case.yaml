# Fig. 1b of Sevcovic & Yazaki (2011): 12 grid points on the 3:1 ellipse,
# placed so that the relative local length r_phi is 1 for
# eps = 0.9: phi(k) = 1 - eps + eps sqrt(1 - eps + eps k^2).
# A static case: time.end = 0 writes the initial polygon as the only snapshot.
name: fig1b-placement-eps09
curve:
  type: ellipse
  a: 3                      # x(l) = (3 cos 2 pi l, sin 2 pi l), axes ratio 3 : 1
  b: 1
  points: 12                # N
  placement: shape-function # solve r_phi = 1 for the positions (Section 3, Example 4)
  placement_shape: smoothed
  placement_epsilon: 0.9
velocity:
  law: curvature            # irrelevant: nothing moves
time:
  end: 0                    # no evolution, one snapshot at t = 0

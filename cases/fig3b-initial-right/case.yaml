# Fig. 3 (right) of Sevcovic & Yazaki (2011): the right non-convex initial test curve of
# Section 6 with N = 100 points at the uniform division x_i = x(i/N) of u in [0, 1].
# A static case: time.end = 0 writes the initial polygon as the only snapshot.
name: fig3b-initial-right
curve:
  type: fig3-right           # the parameterization of Section 6 (flow/case.py, FIG3)
  points: 100               # N
  placement: uniform        # x_i = x(i/N), as in every example of Section 6
velocity:
  law: curvature            # irrelevant: nothing moves
time:
  end: 0                    # no evolution, one snapshot at t = 0

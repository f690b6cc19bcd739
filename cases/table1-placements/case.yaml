# Table 1 of Sevcovic & Yazaki (2011): 12 points on the 3:1 ellipse placed so that the
# relative local length r_phi = 1 (Section 3, Example 4; Section 4). Static: no time step.
# The study (study.yaml) sweeps the five shape functions of the placement.
name: table1-placements
curve:
  type: ellipse
  a: 3
  b: 1
  points: 12
  placement: shape-function
  placement_shape: smoothed   # swept by the study's variants
  placement_epsilon: 0
velocity:
  law: curvature
tangential:
  kind: none
time:
  end: 0                      # static: the initial placement only

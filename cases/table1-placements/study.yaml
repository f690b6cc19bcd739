# Table 1 of Sevcovic & Yazaki (2011): length and area defects of five placements of 12 points
# on the 3:1 ellipse. Run: flow study cases/table1-placements
name: "Table 1: length and area defects of 12 points on the 3:1 ellipse"
case: case.yaml
variants:
  column: placement
  values:
    uniform:        {curve.placement_shape: smoothed, curve.placement_epsilon: 0}
    curv-adj-0.9:   {curve.placement_shape: smoothed, curve.placement_epsilon: 0.9}
    crystalline:    {curve.placement_shape: smoothed, curve.placement_epsilon: 1}
    length-optimal: {curve.placement_shape: power, curve.placement_p: 0.6666666666666666}
    area-optimal:   {curve.placement_shape: power, curve.placement_p: 0.3333333333333333}
measures:
  defects: {}
table:
  - title: "Table 1: Delta_L = 1 - L(X)/L and Delta_A = 1 - A(X)/A (published values withheld)"
    layout: grid
    rows: measure
    columns: placement
    measures: [DL, DA]
    format: ".6f"
    labels:
      uniform: "(a) Uniform eps = 0"
      curv-adj-0.9: "(b) Curv. adj. eps = 0.9"
      crystalline: "(c) Crystalline eps = 1"
      length-optimal: "(e) Length optimal |k|^(2/3)"
      area-optimal: "(f) Area optimal |k|^(1/3)"

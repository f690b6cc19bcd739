# Table 6 of Sevcovic & Yazaki (2011): length and area discrepancies Delta_{L,q}, Delta_{A,q}
# for seven shape functions phi. Run: flow study cases/table6-discrepancy
name: "Table 6: length and area discrepancy, beta = w(nu) k, N = 100"
case: case.yaml
variants:
  column: phi
  values:
    phi_0 = 1:        {tangential.shape: smoothed, tangential.epsilon: 0}
    phi_0.1:          {tangential.shape: smoothed, tangential.epsilon: 0.1}
    phi_0.5:          {tangential.shape: smoothed, tangential.epsilon: 0.5}
    phi_0.9:          {tangential.shape: smoothed, tangential.epsilon: 0.9}
    phi_1 = abs(k):   {tangential.shape: smoothed, tangential.epsilon: 1}
    abs(k)^(2/3):     {tangential.shape: power, tangential.p: 0.6666666666666666}
    abs(k)^(1/3):     {tangential.shape: power, tangential.p: 0.3333333333333333}
measures:
  discrepancy: {exact: weighted-ellipse, T: 1, M: 200}   # t_j = j / 200, j = 0..199
table:
  - title: "Table 6: Delta_{L,q} and Delta_{A,q} (published values withheld)"
    layout: grid
    rows: phi
    columns: measure
    measures: [DL_q1, DL_q2, DL_qinf, DA_q1, DA_q2, DA_qinf]
    format: ".4e"

# bad spec: qlv with beta below 0.1
# expect-field: contact.beta
name: bad_case
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: qlv
  K: 2000.0
  eta: 3000.0
  gamma: 0.5
  beta: 0.05
operating_point:
  force: 5.0
design:
  poles:
  - -5.0
  - -5.0
  - -0.6667
observer:
  Qx: 1.0e-06
  Qp: 0.01
  R: 0.005

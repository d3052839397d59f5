# bad spec: beta = 100: x^beta underflows at any indentation
# expect-field: contact.beta
name: bad_case
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: hunt_crossley
  K: 2000.0
  lambda: 40000.0
  beta: 100.0
operating_point:
  force: 5.0
design:
  poles:
  - -5.0
  - -5.0
observer:
  Qx: 1.0e-06
  Qp: 0.01
  R: 0.005

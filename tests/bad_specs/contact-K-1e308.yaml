# bad spec: a stiffness no tissue has (1e308): no plausible indentation holds the force
# expect-field: contact.K
name: bad_case
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: hunt_crossley
  K: 1.0e+308
  lambda: 40000.0
  beta: 1.23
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

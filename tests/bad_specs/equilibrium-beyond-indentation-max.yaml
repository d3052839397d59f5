# bad spec: the equilibrium (7.7 mm) deeper than the law was identified on (5 mm)
# expect-field: operating_point.force
name: bad_case
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: hunt_crossley
  K: 2000.0
  lambda: 40000.0
  beta: 1.23
operating_point:
  force: 5.0
  indentation_max: 0.005
design:
  poles:
  - -5.0
  - -5.0
observer:
  Qx: 1.0e-06
  Qp: 0.01
  R: 0.005

# bad spec: a bare model name
# expect-field: contact
name: bad_case
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact: elastic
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

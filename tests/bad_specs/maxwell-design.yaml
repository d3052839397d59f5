# bad spec: Maxwell as the design model (no static stiffness)
# expect-field: contact.model
name: bad_case
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: maxwell
  b: 349.58
  alpha: 0.27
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

# bad spec: a Hunt-Crossley option on another model
# expect-field: contact.damping_exponent
name: bad_case
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: kelvin_voigt
  K: 600.0
  b: 100.0
  damping_exponent: beta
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

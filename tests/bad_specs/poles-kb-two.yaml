# bad spec: two poles for the third-order Kelvin-Boltzmann plant
# expect-field: design.poles
name: bad_case
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: kelvin_boltzmann
  K: 636.05
  eta: 156.92
  gamma: 0.052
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

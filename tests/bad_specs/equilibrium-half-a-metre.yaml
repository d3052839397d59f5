# bad spec: a degenerate fit's stiffness (Kelvin-Boltzmann K = 4e-6 N per m): the equilibrium 1.2e9 mm deep
# expect-field: operating_point.force
name: bad_case
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: kelvin_boltzmann
  K: 4.0e-6
  eta: 2333.0
  gamma: 17.85
operating_point:
  force: 5.0
design:
  poles:
  - -5.0
  - -5.0
  - -25.0
observer:
  Qx: 1.0e-06
  Qp: 0.01
  R: 0.005

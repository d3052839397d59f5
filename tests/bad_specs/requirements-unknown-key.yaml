# bad spec: an unknown key in a requirement
# expect-field: requirements[0].why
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
design:
  poles:
  - -5.0
  - -5.0
observer:
  Qx: 1.0e-06
  Qp: 0.01
  R: 0.005
limits:
  u_max: 50.0
  force_max: 15.0
simulation:
  tissue:
    model: hunt_crossley
    K: 2000.0
    lambda: 40000.0
    beta: 1.23
  duration: 6.0
  reference:
    initial: 0.5
    final: 5.0
    step_time: 0.5
  noise_std: 0.0
codegen:
  precision: double
requirements:
- require: verified
  why: x

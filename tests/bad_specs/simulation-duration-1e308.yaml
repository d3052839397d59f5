# bad spec: a duration whose sample count overflows (1e308 s)
# expect-field: simulation.duration
name: qlv_p5
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: qlv
  K: 2000.0
  eta: 3000.0
  gamma: 0.5
  beta: 1.23
operating_point:
  force: 5.0
design:
  poles: [-5.0, -5.0, -0.6667]
observer:
  Qx: 1.0e-6
  Qp: 1.0e-2
  R: 0.005
  initial_state: rest  # start the observer at rest at the first measured force (docs/spec.md)
limits:
  u_max: 50.0
  force_max: 15.0
simulation:
  tissue: {model: qlv, K: 2000.0, eta: 3000.0, gamma: 0.5, beta: 1.23}
  duration: 1.0e+308
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
  noise_std: 0.0
codegen:
  precision: double

# The Kelvin-Boltzmann of eq. 40 (Table 2 means) controller (pole 2 rad/s) with the observer started at rest (initial_state: rest),
# simulated against the paper's Hunt-Crossley tissue (eq. 39).
name: kb_p2_rest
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
  poles: [-2.0, -2.0, -10.0]  # third pole at -5p (docs/method.md, "State feedback")
observer:
  Qx: 1.0e-6
  Qp: 1.0e-2
  R: 0.005
  initial_state: rest      # the observer starts at the plant's rest state at y0 (extension)
limits:
  u_max: 50.0
  force_max: 15.0
simulation:
  tissue: {model: hunt_crossley, K: 2000.0, lambda: 40000.0, beta: 1.23}
  duration: 6.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
  noise_std: 0.0
codegen:
  precision: double

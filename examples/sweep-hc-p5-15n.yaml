# Paper Remark 2: the HC controller linearized at 5 N (pole 5 rad/s) asked for 15 N,
# simulated against the paper's Hunt-Crossley tissue (eq. 39).
name: sweep_hc_p5_15n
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
  poles: [-5.0, -5.0]
observer:
  Qx: 1.0e-6
  Qp: 1.0e-2
  R: 0.005
limits:
  u_max: 50.0
  force_max: 25.0
simulation:
  tissue: {model: hunt_crossley, K: 2000.0, lambda: 40000.0, beta: 1.23}
  duration: 6.0
  reference: {initial: 0.5, final: 15.0, step_time: 0.5}
  noise_std: 0.0
codegen:
  precision: double

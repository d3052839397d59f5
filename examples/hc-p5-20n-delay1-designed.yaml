# The same 5 N design made for the one sample of delay, without a schedule: stable at 20 N,
# but its frozen phase margin there is 9 deg (compare with hc-p5-scheduled.yaml).
name: hc_p5_20n_delay1_designed
sample_time: 0.001
robot:
  velocity_damping: 0.05
  delay_samples: 1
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
  force_max: 60.0
simulation:
  tissue: {model: hunt_crossley, K: 2000.0, lambda: 40000.0, beta: 1.23}
  duration: 6.0
  delay_samples: 1
  reference: {initial: 0.5, final: 20.0, step_time: 0.5}
  noise_std: 0.0
codegen:
  precision: double

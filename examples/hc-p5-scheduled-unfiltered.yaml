# The scheduled design of hc-p5-scheduled.yaml without its reference filter: the same loop,
# the same margins, but the 0.5 -> 20 N step overshoots by 14 % of the step (the tissue's zero
# -K_tilde/lambda_tilde, 2.6 rad/s at 20 N, is slower than the placed poles at -5 rad/s).
name: hc_p5_sched_unfiltered
sample_time: 0.001
robot:
  velocity_damping: 0.05
  delay_samples: 1  # designed for the loop delay it meets
contact:
  model: hunt_crossley
  K: 2000.0
  lambda: 40000.0
  beta: 1.23
operating_point:
  force: 5.0
  schedule: [2.0, 5.0, 10.0, 20.0]  # [N]: one design per force
  schedule_on: estimate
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
uncertainty:  # set-points over the whole range, one sample of delay
  reference: {final: {dist: uniform, low: 2.0, high: 20.0}}
  robot: {delay_samples: 1}
  samples: 1000
  seed: 0
codegen:
  precision: double

# Gain scheduling over the force range (docs/method.md, "Gain scheduling"): the paper's
# Hunt-Crossley p = 5 design made at 2, 5, 10 and 20 N, for one sample of loop delay, and
# interpolated on the observer's force estimate. Its frozen-point phase margin stays near
# 60 deg from 2 to 20 N, where the one 5 N design (made for the same delay) falls to 9 deg
# at 20 N, and the 5 N design made without the delay is unstable above 18.6 N. The reference
# filter (docs/method.md, "The reference filter") cancels the plant zero the poles cannot
# move: without it the 0.5 -> 20 N step overshoots 14 % (hc-p5-scheduled-unfiltered.yaml).
name: hc_p5_sched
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
  reference_filter: plant_zero  # r through a first-order filter whose pole is the plant's zero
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

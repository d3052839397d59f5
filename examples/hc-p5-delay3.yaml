# The paper's HC p = 5 design made for 3 samples of loop delay (robot.delay_samples: the design model
# carries a 3-sample command buffer, its poles at z = 0), simulated with 3 samples of delay.
name: hc_p5_delay3
sample_time: 0.001
robot:
  velocity_damping: 0.05
  delay_samples: 3          # known loop delay [samples]: the design model's command buffer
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
  force_max: 15.0
simulation:
  tissue: {model: hunt_crossley, K: 2000.0, lambda: 40000.0, beta: 1.23}
  duration: 6.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
  noise_std: 0.0
codegen:
  precision: double

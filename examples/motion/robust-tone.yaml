# The delay-robust observer (Qp = 1e-6) on tissue moving 1 mm at 1.2 Hz, without a motion model.
name: robust_tone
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
  Qp: 1.0e-6
  R: 0.005
limits:
  u_max: 50.0
  force_max: 15.0
simulation:
  tissue: {model: hunt_crossley, K: 2000.0, lambda: 40000.0, beta: 1.23}
  duration: 10.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
  noise_std: 0.0
  surface:
    motion:
      - {amplitude: 0.001, frequency: 1.2}
codegen:
  precision: double

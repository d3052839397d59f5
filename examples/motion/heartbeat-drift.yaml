# heartbeat-model.yaml when the heart rate is not the modelled one: every sinusoid of the surface
# drawn 0.8 to 1.2 times its frequency (a 72 bpm model against 58-86 bpm).
#   hcsynth robustness examples/motion/heartbeat-drift.yaml
name: heartbeat_drift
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
  motion: {frequencies: [1.2], harmonics: 3, Q: 1.0e-8}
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
      - {amplitude: 0.0005, frequency: 2.4}
      - {amplitude: 0.00025, frequency: 3.6}
codegen:
  precision: double
uncertainty:
  surface:
    frequency_scale: {dist: uniform, low: 0.8, high: 1.2}
  samples: 200
  seed: 0

# examples/hc-p5-heartbeat-model.yaml on the heartbeat-like surface of paper-heartbeat.yaml:
# the same delay-robust observer, with the motion modelled.
#   hcsynth simulate examples/motion/heartbeat-model.yaml --plot heartbeat-model.png
name: heartbeat_model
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

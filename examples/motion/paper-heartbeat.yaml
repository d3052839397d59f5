# The paper's HC p = 5 design with a slow, delay-robust observer (Qp = 1e-6) pressing on tissue that
# moves with a heartbeat-like motion: 1 mm at 1.2 Hz and two harmonics (issue 26).
#   hcsynth simulate examples/motion/paper-heartbeat.yaml --plot heartbeat.png
name: paper_heartbeat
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
      - {amplitude: 0.0005, frequency: 2.4}
      - {amplitude: 0.00025, frequency: 3.6}
codegen:
  precision: double

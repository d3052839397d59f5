# robust-hc-p5.yaml with its tissue bounded: each parameter uniform over the normal's mean +-3
# standard deviations (the box hcsynth certify proves over), so that every draw lies in the
# certified box.  hcsynth tune examples/tuning/robust-hc-p5-box.yaml -o tuned.yaml --require ... (README)
name: robust_hc_p5_box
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
  force_max: 30.0
simulation:
  duration: 6.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
uncertainty:
  tissue:
    model: hunt_crossley
    K: {dist: uniform, low: 904.77, high: 2559.69}
    lambda: {dist: uniform, low: 37946.87, high: 45836.27}
    beta: {dist: uniform, low: 1.14, high: 1.32}
  robot:
    gain: {dist: uniform, low: 0.7, high: 1.3}
    delay_samples: {dist: choice, values: [0, 1, 2, 3, 4, 5]}
  reference:
    final: {dist: uniform, low: 2.0, high: 20.0}
  samples: 1000
  seed: 0

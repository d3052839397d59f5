# The paper's HC p = 5 design (Sec. 5.2) over what a real set-up varies: the tissue over the
# spreads of the paper's Table 2, a robot gain error of +-30 %, 0 to 5 samples of loop delay
# and set-points from 2 to 20 N.  hcsynth robustness examples/robust-hc-p5.yaml --plot robust.png
name: robust_hc_p5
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
    K: {dist: normal, mean: 1732.23, std: 275.82}
    lambda: {dist: normal, mean: 41891.57, std: 1314.90}
    beta: {dist: normal, mean: 1.23, std: 0.03}
  robot:
    gain: {dist: uniform, low: 0.7, high: 1.3}
    delay_samples: {dist: choice, values: [0, 1, 2, 3, 4, 5]}
  reference:
    final: {dist: uniform, low: 2.0, high: 20.0}
  samples: 1000
  seed: 0

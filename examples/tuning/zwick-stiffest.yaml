# A stiff specimen's design, made by hand: zwick-population.yaml designed on FF1_1B (K = 1.68e7,
# beta = 3.03: at 0.212 N 843 N/m at once and 262 N/m relaxed, among the stiffest of the 17, and
# the tissue of certify's counterexample to the median specimen's design), the third pole
# moved to that tissue's plant zero (-K/eta) as identify places it. Stable on every draw and proved
# over the box, but slow: the README's "Tuning to requirements" sets it beside the tuned one.
name: zwick_qlv
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:  # FF1_1B in zwick-qlv-tissues.yaml
  model: qlv
  K: 16788700.0
  eta: 93608900.0
  gamma: 1.72974
  beta: 3.02577
operating_point:
  force: 0.212
  indentation_max: 0.00680004
design:
  poles: [-5.0, -5.0, -0.17935]  # the third on the plant zero -K/eta
observer:
  Qx: 1.0e-06
  Qp: 0.01
  R: 4.225e-08  # the variance of the force noise measured before contact (0.206 mN rms)
limits:
  u_max: 50.0
  force_max: 0.636
simulation:
  tissue: {model: qlv, K: 43720.8, eta: 277097.0, gamma: 1.8761, beta: 2.25666}
  duration: 6.0
  reference: {initial: 0.0212, final: 0.212, step_time: 0.5}
uncertainty:
  tissue:
    population: zwick-qlv-tissues.yaml
  robot:
    gain: {dist: uniform, low: 0.7, high: 1.3}
    delay_samples: {dist: choice, values: [0, 1, 2]}
  reference:
    final: {dist: uniform, low: 0.05, high: 0.3}
  samples: 1000
  seed: 0

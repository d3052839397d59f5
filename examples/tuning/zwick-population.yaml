# The measured tissue population (docs/method.md, "Identification"): the 17 relaxation tests of
# shared/data/relaxation-zwick fitted with qlv (zwick-qlv-tissues.yaml, written by
#   hcsynth identify relaxation-zwick/*.csv --model qlv --population zwick-qlv-tissues.yaml),
# and the design identify emits for the median specimen (RDG2_1A, K = 4.4e4:
#   hcsynth identify relaxation-zwick/RDG2_1A.csv --model qlv --emit-spec FILE).
# Over the population, a robot gain error of +-30 %, 0-2 samples of loop delay and set-points
# of 0.05-0.3 N (within the depth every specimen was measured to, but for a few of the
# softest at the top), that design is unstable on some draws (docs: README, "Tuning to
# requirements"); the stiffest specimen's design (zwick-stiffest.yaml) is stable on all, but
# slow, and a tuned one (zwick-tuned.yaml) is both.
name: zwick_qlv
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: qlv
  K: 43720.8
  eta: 277097.0
  gamma: 1.8761
  beta: 2.25666
operating_point:
  force: 0.212
  indentation_max: 0.00600009
design:
  poles: [-5.0, -5.0, -0.1578]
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

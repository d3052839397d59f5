# tuned by: hcsynth tune examples/tuning/zwick-stiffest.yaml -o examples/tuning/zwick-stiffest-tuned.yaml --require 'p_unstable<=0' --require 'p_overshoot<=0' --require 'phase_margin_deg.p5>=45' --require certified --budget 300 --workers 2 --fresh-samples 10000 --csv /tmp/popx/trace-s.csv --plot /tmp/popx/tune-s.png
# objective: minimize rise_time_s.p95 over the uncertainty (200 common draws, seed 0)
# required: p_unstable<=0, p_overshoot<=0, phase_margin_deg.p5>=45, certified, p_force_limit<=0
# knobs moved: poles, Qx, Qp, R, tissue, delay_samples, delay_poles, schedule, schedule_on, reference_filter
# found: candidate 154 of 300: rise_time_s.p95 = 0.433; p_unstable<=0 -> 0; phase_margin_deg.p5>=45 -> 52.341; p_overshoot<=0 -> 0; p_force_limit<=0 -> 0
# fresh draws: 10000 (seed 1): rise_time_s.p95 = 0.433; p_unstable<=0 -> 0; p_overshoot<=0 -> 0; phase_margin_deg.p5>=45 -> 50.909; certified -> proved; p_force_limit<=0 -> 0
# certificate: proved: every frozen loop of the uncertainty box Schur-stable (hcsynth certify)
name: zwick_qlv
sample_time: 0.001
robot:
  velocity_damping: 0.05
  delay_samples: 2  # tuned; was absent
contact:
  model: qlv
  K: 16788700.0
  eta: 93608900.0
  gamma: 1.72974
  beta: 3.02577
operating_point:
  force: 0.212
  indentation_max: 0.00680004
design:
  poles:  # tuned; was [-5, -5, -0.17935]
  - -31.47748122708523
  - -4.999999999999998
  - -0.17934999999999998
observer:
  Qx: 1.0e-06
  Qp: 0.01
  R: 4.2250000000000024e-07  # tuned; was 4.225e-08
  gain: steady_state
  initial_state: zero
limits:
  u_max: 50.0
  force_max: 0.636
simulation:
  tissue:
    model: qlv
    K: 43720.8
    eta: 277097.0
    gamma: 1.8761
    beta: 2.25666
  duration: 6.0
  reference:
    initial: 0.0212
    final: 0.212
    step_time: 0.5
  noise_std: 0.0
  seed: 0
  delay_samples: 0  # kept; was implied
codegen:
  precision: double
uncertainty:
  tissue:
    population: zwick-qlv-tissues.yaml
  robot:
    gain:
      dist: uniform
      low: 0.7
      high: 1.3
    velocity_damping: 0.05
    delay_samples:
      dist: choice
      values:
      - 0
      - 1
      - 2
  sensor:
    noise_std: 0.0
    bias: 0.0
  reference:
    final:
      dist: uniform
      low: 0.05
      high: 0.3
  samples: 1000
  seed: 0

# tuned by: hcsynth tune examples/tuning/zwick-population.yaml -o examples/tuning/zwick-tuned.yaml --require 'p_unstable<=0' --require 'p_overshoot<=0' --require 'phase_margin_deg.p5>=45' --require certified --budget 300 --workers 2 --fresh-samples 10000 --csv /tmp/popx/trace.csv --plot /tmp/popx/tune.png
# objective: minimize rise_time_s.p95 over the uncertainty (200 common draws, seed 0)
# required: p_unstable<=0, p_overshoot<=0, phase_margin_deg.p5>=45, certified, p_force_limit<=0
# knobs moved: poles, Qx, Qp, R, tissue, delay_samples, delay_poles, schedule, schedule_on, reference_filter
# found: candidate 200 of 300: rise_time_s.p95 = 1.5091; p_unstable<=0 -> 0; phase_margin_deg.p5>=45 -> 45.2474; p_overshoot<=0 -> 0; p_force_limit<=0 -> 0
# fresh draws: 10000 (seed 1): rise_time_s.p95 = 1.80715; p_unstable<=0 -> 0; p_overshoot<=0 -> 0; phase_margin_deg.p5>=45 -> 45.2208; certified -> proved; p_force_limit<=0 -> 0
# certificate: proved: every frozen loop of the uncertainty box Schur-stable (hcsynth certify)
name: zwick_qlv
sample_time: 0.001
robot:
  velocity_damping: 0.05
  delay_samples: 2  # tuned; was absent
contact:
  model: qlv
  K: 16788700.0  # tuned; was 43720.8
  eta: 93608900.0  # tuned; was 277097
  gamma: 1.72974  # tuned; was 1.8761
  beta: 3.02577  # tuned; was 2.25666
operating_point:
  force: 0.212
  indentation_max: 0.00680004  # tuned; was 0.00600009
  schedule:  # tuned; was absent
  - 0.05
  - 0.3
  schedule_on: estimate  # tuned; was absent
design:
  poles:  # tuned; was [-5, -5, -0.1578]
  - -0.16576749610662003
  - -20.180517720651284
  - -16.518943378181593
  delay_poles:  # tuned; was absent
  - -5126.269840215538
  - -5126.269840215538
observer:
  Qx: 1.7997475847061757e-05  # tuned; was 1e-06
  Qp: 0.315733030789367  # tuned; was 0.01
  R: 2.0698572811903284e-07  # tuned; was 4.225e-08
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

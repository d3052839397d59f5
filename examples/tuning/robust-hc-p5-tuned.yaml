# tuned by: hcsynth tune examples/tuning/robust-hc-p5-box.yaml -o examples/tuning/robust-hc-p5-tuned.yaml --require 'p_unstable<=0' --require 'rise_time_s.p95<=0.8' --require 'overshoot_n.p95<=0.3' --require 'phase_margin_deg.p5>=35' --require certified --budget 300 --starts 2 --fresh-samples 10000 --workers 2 --free poles --free Qp --free delay --free schedule --free schedule_on --free reference_filter
# objective: minimize rise_time_s.p95 over the uncertainty (200 common draws, seed 0)
# required: p_unstable<=0, rise_time_s.p95<=0.8, overshoot_n.p95<=0.3, phase_margin_deg.p5>=35, certified, p_force_limit<=0
# knobs moved: poles, Qp, delay_samples, schedule, schedule_on, reference_filter
# found: candidate 280 of 300: rise_time_s.p95 = 0.397; p_unstable<=0 -> 0; phase_margin_deg.p5>=35 -> 37.8817; rise_time_s.p95<=0.8 -> 0.397; overshoot_n.p95<=0.3 -> 0.0265461; p_force_limit<=0 -> 0
# fresh draws: 10000 (seed 1): rise_time_s.p95 = 0.399; p_unstable<=0 -> 0; rise_time_s.p95<=0.8 -> 0.399; overshoot_n.p95<=0.3 -> 0.0279454; phase_margin_deg.p5>=35 -> 37.1773; certified -> proved; p_force_limit<=0 -> 0
# certificate: proved: every frozen loop of the uncertainty box Schur-stable (hcsynth certify)
name: robust_hc_p5_box
sample_time: 0.001
robot:
  velocity_damping: 0.05
  delay_samples: 5  # tuned; was absent
contact:
  model: hunt_crossley
  K: 2000.0
  lambda: 40000.0
  beta: 1.23
operating_point:
  force: 5.0
  schedule:  # tuned; was absent
  - 2.0
  - 3.17
  - 5.024
  - 7.962
  - 12.62
  - 20.0
  schedule_on: reference  # tuned; was absent
design:
  poles:  # tuned; was [-5, -5]
  - -8.986449561230685
  - -7.479735043585607
  reference_filter: plant_zero  # tuned; was absent
observer:
  Qx: 1.0e-06
  Qp: 3.162277660168379e-06  # tuned; was 0.01
  R: 0.005
  gain: steady_state
  initial_state: zero
limits:
  u_max: 50.0
  force_max: 30.0
simulation:
  tissue:
    model: hunt_crossley
    K: 2000.0
    lambda: 40000.0
    beta: 1.23
  duration: 6.0
  reference:
    initial: 0.5
    final: 5.0
    step_time: 0.5
  noise_std: 0.0
  seed: 0
  delay_samples: 0  # kept; was implied
codegen:
  precision: double
uncertainty:
  tissue:
    model: hunt_crossley
    K:
      dist: uniform
      low: 904.77
      high: 2559.69
    lambda:
      dist: uniform
      low: 37946.87
      high: 45836.27
    beta:
      dist: uniform
      low: 1.14
      high: 1.32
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
      - 3
      - 4
      - 5
  sensor:
    noise_std: 0.0
    bias: 0.0
  reference:
    final:
      dist: uniform
      low: 2.0
      high: 20.0
  samples: 1000
  seed: 0

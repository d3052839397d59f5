# The dossier's example (hcsynth report, docs/method.md "Requirements and the dossier"): the
# tuned robust design of examples/tuning/robust-hc-p5-tuned.yaml with the requirements a
# reviewer traces, each to its evidence.
#   hcsynth report examples/dossier/robust-tuned.yaml -o dossier
name: robust_tuned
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
requirements:
  - {id: R-1, text: "No instability anywhere in the box of tissues, robot gains, delays and set-points", require: certified}
  - {id: R-2, text: "No drawn closed loop unstable", require: "p_unstable<=0"}
  - {id: R-3, text: "95 % of the loops reach the set-point (10-90 %) within 0.8 s", require: "rise_time_s.p95<=0.8"}
  - {id: R-4, text: "95 % of the loops overshoot by at most 0.3 N", require: "overshoot_n.p95<=0.3"}
  - {id: R-5, text: "The force limit is never reached", require: "p_force_limit<=0"}
  - {id: R-6, text: "Nominal phase margin at least 30 deg", require: "phase_margin_deg.design>=30"}
  - {id: R-7, text: "Every compiled target and precision equals the reference", require: verified}
  - {id: R-8, text: "The generated C is MISRA C:2012 clean", require: misra_clean}
  - {id: R-9, text: "The controller fits 4 KiB of flash on the Cortex-M4", require: "flash_bytes.m4<=4096"}

# The toy law's example (docs/extending.md): the paper's p = 5 design on a stiffening
# Kelvin-Voigt tissue, and its robustness over the toy triangular distribution.
name: toy_stiff
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: stiffening_kelvin_voigt
  K: 600.0
  k3: 2.0e6
  b: 100.0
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
  duration: 4.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
uncertainty:
  tissue:
    model: stiffening_kelvin_voigt
    K: {dist: triangular, low: 450.0, high: 750.0}
    k3: {dist: triangular, low: 1.0e6, high: 3.0e6}
    b: {dist: uniform, low: 80.0, high: 120.0}
  robot:
    gain: {dist: triangular, low: 0.7, high: 1.3}
    delay_samples: {dist: choice, values: [0, 1, 2]}
  reference:
    final: {dist: triangular, low: 2.0, high: 10.0}
  samples: 200
  seed: 3

# examples/qlv-p5.yaml (Fung's quasi-linear tissue) on a surface that breathes: 0.5 mm at
# 0.25 Hz. The law's force state follows the indentation relative to the moving surface.
#   hcsynth simulate examples/motion/qlv-breathing.yaml --plot breathing.png
name: qlv_breathing
sample_time: 0.001
robot:
  velocity_damping: 0.05
contact:
  model: qlv
  K: 2000.0
  eta: 3000.0
  gamma: 0.5
  beta: 1.23
operating_point:
  force: 5.0
design:
  poles: [-5.0, -5.0, -0.6667]
observer:
  Qx: 1.0e-6
  Qp: 1.0e-2
  R: 0.005
  initial_state: rest  # start the observer at rest at the first measured force (docs/spec.md)
limits:
  u_max: 50.0
  force_max: 15.0
simulation:
  surface:
    motion:
      - {amplitude: 0.0005, frequency: 0.25}
  tissue: {model: qlv, K: 2000.0, eta: 3000.0, gamma: 0.5, beta: 1.23}
  duration: 6.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
  noise_std: 0.0
codegen:
  precision: double

# The paper's HC p = 5 design while the tissue surface retreats 10 mm in 20 ms at 3 s
# (retreat-10mm-20ms.csv): the controller chases it, loses contact and peaks on re-contact.
#   hcsynth simulate examples/motion/paper-retreat.yaml --plot retreat.png
name: paper_retreat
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
  tissue: {model: hunt_crossley, K: 2000.0, lambda: 40000.0, beta: 1.23}
  duration: 6.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
  noise_std: 0.0
  surface:
    file: retreat-10mm-20ms.csv
codegen:
  precision: double

# The paper's HC p = 5 design with the contact life cycle (docs/method.md, "The contact life
# cycle"): it starts 5 mm before the tissue, approaches at 10 mm/s, engages the force loop on
# contact, and when the surface retreats 10 mm in 20 ms at 3 s (motion/retreat-10mm-20ms.csv) it
# detects the loss, freezes its estimate, approaches again and re-engages.
#   hcsynth simulate examples/hc-p5-lifecycle.yaml --plot lifecycle.png
name: hc_p5_lifecycle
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
  force_max: 15.0
lifecycle:
  approach_velocity: 0.01       # m/s toward the surface while out of contact
  approach_time_constant: 0.05  # s: how fast the axis model's velocity reaches it
  contact_force: 0.2            # N, for contact_samples samples: engage
  contact_samples: 3
  loss_force: 0.05              # N, for loss_samples samples: contact lost
  loss_samples: 5
simulation:
  tissue: {model: hunt_crossley, K: 2000.0, lambda: 40000.0, beta: 1.23}
  duration: 6.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.0}
  start: free
  gap: 0.005
  surface:
    file: motion/retreat-10mm-20ms.csv
codegen:
  precision: double

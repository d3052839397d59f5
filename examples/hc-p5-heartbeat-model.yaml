# The paper's HC p = 5 design with a delay-robust observer (Qp = 1e-6) that also models a
# heartbeat: resonators at 1.2 Hz and its 2nd and 3rd harmonics in the active observer
# (design.motion; docs/method.md, "Motion rejection"). Simulated on still tissue here;
# examples/motion/heartbeat-model.yaml presses it on a beating surface.
name: hc_p5_heartbeat_model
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
  motion: {frequencies: [1.2], harmonics: 3, Q: 1.0e-8}
observer:
  Qx: 1.0e-6
  Qp: 1.0e-6
  R: 0.005
limits:
  u_max: 50.0
  force_max: 15.0
simulation:
  tissue: {model: hunt_crossley, K: 2000.0, lambda: 40000.0, beta: 1.23}
  duration: 10.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
  noise_std: 0.0
codegen:
  precision: double

# A tissue that stiffens and relaxes (Fung's quasi-linear law, docs/method.md "Contact
# laws"): the paper's stiffness K x^beta as the relaxed response, three times that at once
# (eta/gamma = 3 K), relaxing in gamma = 0.5 s. Designed on the law itself, poles -5, -5 and
# the third on the plant's zero -K/eta (the same at every force): no overshoot. The observer
# starts at rest, so the slow third pole does not have to recover the initial level.
name: qlv_p5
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
  tissue: {model: qlv, K: 2000.0, eta: 3000.0, gamma: 0.5, beta: 1.23}
  duration: 6.0
  reference: {initial: 0.5, final: 5.0, step_time: 0.5}
  noise_std: 0.0
codegen:
  precision: double

# The hardening corpus (issue 28): each case is a command on a spec made from a base example
# with a few keys replaced (dotted paths), and what must come out. tests/run_corpus.py runs
# them (and mutated variants) with a per-case timeout; tests/cli/test_cli_corpus.py runs it.
- {name: drawn-beta-0.05, base: robust-hc-p5, set: {uncertainty.tissue.beta: {dist: uniform, low: 0.05, high: 0.06}}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty.tissue.beta}
- {name: drawn-beta-0.01-50, base: robust-hc-p5, set: {uncertainty.tissue.beta: {dist: uniform, low: 0.01, high: 50}}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty.tissue.beta}
- {name: drawn-K-1e308, base: robust-hc-p5, set: {uncertainty.tissue.K: {dist: uniform, low: 1.0e307, high: 1.0e308}}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty}
- {name: set-point-1e-300, base: robust-hc-p5, set: {uncertainty.reference.final: {dist: uniform, low: 1.0e-300, high: 2.0e-300}}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty}
- {name: lognormal-std-1e200, base: robust-hc-p5, set: {uncertainty.tissue.K: {dist: lognormal, mean: 2000, std: 1.0e200}}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty.tissue.K.std}
- {name: delay-choice-1000, base: robust-hc-p5, set: {uncertainty.robot.delay_samples: {dist: choice, values: [1000]}}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty.robot.delay_samples}
- {name: delay-150-at-10ms, base: robust-hc-p5, set: {sample_time: 0.01, uncertainty.robot.delay_samples: {dist: choice, values: [150]}}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty.robot.delay_samples}
- {name: design-delay-100, base: paper-hc-p5, set: {robot.delay_samples: 100}, args: [design], exit: 2, field: robot.delay_samples}
- {name: some-draws-out-of-range, base: robust-hc-p5, set: {uncertainty.tissue.K: {dist: uniform, low: 1.0e-3, high: 3000}, uncertainty.tissue.beta: {dist: uniform, low: 0.5, high: 3}}, args: [robustness, --samples, "20"], exit: 0, stdout: n_invalid}
- {name: seed-2-64, base: paper-hc-p5, set: {simulation.seed: 18446744073709551616, simulation.noise_std: 0.01}, args: [simulate], exit: 2, field: simulation.seed}
- {name: population-dev-null, base: robust-hc-p5, set: {uncertainty.tissue: {population: /dev/null}}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty.tissue.population, stderr: not a regular file}
- {name: population-dot, base: robust-hc-p5, set: {uncertainty.tissue: {population: .}}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty.tissue.population, stderr: a folder}
- {name: delay-20-simulated, base: paper-hc-p5, set: {simulation.delay_samples: 20}, args: [simulate], exit: 1, stdout: "FLAGGED:"}
- {name: delay-20-compared, base: paper-hc-p5, set: {simulation.delay_samples: 20}, args: [compare], exit: 0, stdout: unstable}
- {name: generate-long-name, base: paper-hc-p5, set: {}, args: [generate, -o, "@LONG"], exit: 2, field: "-o"}
- {name: scheduler-tls, base: robust-hc-p5, set: {}, args: [robustness, --samples, "4", --scheduler, "tls://127.0.0.1:8786"], exit: 2, field: --scheduler}
- {name: scheduler-no-scheme, base: robust-hc-p5, set: {}, args: [robustness, --samples, "4", --scheduler, "127.0.0.1:8786"], exit: 2, field: --scheduler}
- {name: worst-by-typo, base: robust-hc-p5, set: {}, args: [robustness, --samples, "4", --worst-by, mfe], exit: 2}
- {name: fail-on-typo, base: paper-hc-p5, set: {}, args: [simulate, --fail-on, "unstable,typo"], exit: 2, field: --fail-on}
- {name: qlv-filter-on-its-zero, base: qlv-p5, set: {design.reference_filter: plant_zero}, args: [design], exit: 2, field: design.reference_filter}
- {name: robot-gain-1e5, base: paper-hc-p5, set: {simulation.robot_gain: 1.0e5}, args: [simulate, --fail-on, none], exit: 0, stdout: unstable}
- {name: lambda-1e308, base: paper-hc-p5, set: {contact.lambda: 1.0e308}, args: [simulate], exit: 2, field: contact}
- {name: drawn-gain-1e-320, base: robust-hc-p5, set: {uncertainty.robot.gain: 1.0e-320}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty.robot.gain}
- {name: drawn-gain-1e308, base: robust-hc-p5, set: {uncertainty.robot.gain: 1.0e+308}, args: [robustness, --samples, "4"], exit: 2, field: uncertainty.robot.gain}
- {name: sim-gain-1e-320, base: paper-hc-p5, set: {simulation.robot_gain: 1.0e-320}, args: [simulate], exit: 2, field: simulation.robot_gain}

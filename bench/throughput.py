"""Closed-loop simulation throughput: the pure-Python reference loop, a straightforward
vectorized-numpy batch (the baseline, written here for the benchmark), hcsynth's batch
(hcsynth.sim.batch: the generated step's program evaluated on arrays) and hcsynth's fast path,
the robustness engine (the same loops on the step printed lane-wise and compiled; where a host
compiler is)."""

from __future__ import annotations

import time

import numpy as np

from hcsynth import metrics, simulate
from hcsynth.physics.axis import advance, transition
from hcsynth.physics.equilibrium import equilibria
from hcsynth.physics.laws import Contact, tissue_force
from hcsynth.sim.batch import simulate_batch, spec_lanes, table2_tissues
from hcsynth.spec import Reference


def naive_batch(d, params: dict, reference: Reference, duration: float):
    """The same closed loop written the obvious way: dense matrix products on (batch, m) arrays."""
    ts = d.sample_time
    n = int(round(duration / ts))
    kv = d.spec.velocity_damping
    tissue = Contact("hunt_crossley", params)
    E, eu = transition(tissue, kv, ts)
    batch = len(params["K"])
    x = equilibria("hunt_crossley", params, reference.initial)
    v = np.zeros(batch)
    xa = np.zeros((batch, d.order + 1))
    u = np.zeros(batch)
    umax = d.spec.limits.u_max
    acc_abs = np.zeros(batch)
    for k in range(n):
        r = reference.final if k * ts >= reference.step_time else reference.initial
        F = tissue_force(tissue, x, v)
        if k == 0:
            xa[:, 0] = F
        xp = xa @ d.Phi_a.T + u[:, None] * d.Gamma_a.T
        e = F - xp[:, 0]
        xa = xp + e[:, None] * d.kalman_gain.T
        u = d.Lr * r - xa @ d.L_aug[0]
        if umax is not None:
            u = np.clip(u, -umax, umax)
        acc_abs += np.abs(F - r)
        x, v = advance(E, eu, (x, v), u)
    return acc_abs / n


def run(d, batch: int = 10000, duration: float | None = None, reference_runs: int = 3, check: int = 5,
        progress=print) -> dict:
    sim = d.spec.simulation
    duration = sim.duration if duration is None else duration
    ref = sim.reference
    params = table2_tissues(batch, seed=2)
    rng = np.random.default_rng(3)
    picks = sorted(rng.choice(batch, size=min(check, batch), replace=False).tolist())

    progress(f"throughput: {reference_runs} runs of the pure-Python reference loop")
    t0 = time.perf_counter()
    refs = {}
    for i in picks[:reference_runs]:
        c = Contact("hunt_crossley", {k: float(params[k][i]) for k in params})
        refs[i] = simulate(d, tissue=c, duration=duration)
    t_ref = (time.perf_counter() - t0) / len(refs)
    for i in picks[reference_runs:]:
        refs[i] = simulate(d, tissue=Contact("hunt_crossley", {k: float(params[k][i]) for k in params}),
                           duration=duration)

    progress(f"throughput: naive numpy batch of {batch}")
    t0 = time.perf_counter()
    naive_mfe = naive_batch(d, params, ref, duration)
    t_naive = time.perf_counter() - t0

    progress(f"throughput: hcsynth batch of {batch}")
    t0 = time.perf_counter()
    res = simulate_batch(d, "hunt_crossley", params, duration=duration, keep=picks)
    t_fast = time.perf_counter() - t0

    engine = _engine_batch(d, params, duration, progress)

    def worst_metric_of(result):
        worst = 0.0
        for i in picks:
            for key, val in metrics(refs[i], ref).items():
                if val is not None:
                    worst = max(worst, abs(float(result.metrics[key][i]) - val) / max(1.0, abs(val)))
        return worst

    worst_F = max(float(np.max(np.abs(res.kept[i]["F"] - refs[i].F))) for i in picks)
    worst_metric = worst_metric_of(res)
    worst_naive = max(abs(float(naive_mfe[i]) - metrics(refs[i], ref)["mfe_n"]) for i in picks)
    return {
        "batch": batch, "duration_s": duration, "steps": int(round(duration / d.sample_time)),
        "reference_loop_sims_per_s": 1.0 / t_ref,
        "naive_numpy_batch_sims_per_s": batch / t_naive,
        "hcsynth_batch_sims_per_s": batch / t_fast,
        "hcsynth_batch_wall_s": t_fast,
        "naive_numpy_batch_wall_s": t_naive,
        "ratio_hcsynth_to_naive": (batch / t_fast) / (batch / t_naive),
        "ratio_hcsynth_to_reference": (batch / t_fast) * t_ref,
        "checked_tissues": picks,
        "max_abs_force_diff_vs_reference_n": worst_F,
        "max_rel_metric_diff_vs_reference": worst_metric,
        "naive_max_abs_mfe_diff_vs_reference_n": worst_naive,
        **({"engine_sims_per_s": batch / engine[1], "engine_wall_s": engine[1],
            "engine_max_rel_metric_diff_vs_reference": worst_metric_of(engine[0])} if engine else {}),
    }


def _engine_batch(d, params: dict, duration: float, progress):
    """(result, seconds) of the same loops on the robustness engine, built and loaded before the
    clock; None where no host compiler builds it."""
    from hcsynth.robust.engine import c_engine_available, run_lanes_c

    if not c_engine_available():
        return None
    lanes = spec_lanes(d, "hunt_crossley", params)
    steps = int(round(duration / d.sample_time))
    run_lanes_c(d, lanes.take(np.arange(8)), steps)  # the build and the load
    progress(f"throughput: the robustness engine on the {lanes.size} loops")
    t0 = time.perf_counter()
    out = run_lanes_c(d, lanes, steps)
    return out, time.perf_counter() - t0

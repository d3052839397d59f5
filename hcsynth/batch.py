"""Many closed loops at once: one controller against a batch of tissues (Monte Carlo).

The controller is the same straight-line program as the Python reference and the
generated C (:func:`hcsynth.step.evaluate`), run on numpy arrays, one element per
tissue, with the same safety rules; the tissues are the same laws
(:data:`hcsynth.contact.RHS`) on per-tissue parameter arrays, and the robot axis the
same exact ZOH. Metrics (method.md sec. 7) are accumulated on the fly, so memory
stays O(batch) whatever the duration.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .contact import LAG, RHS
from .plant import expm
from .spec import MODEL_PARAMETERS, Reference
from .step import (FAULT_FORCE_LIMIT, FAULT_NONFINITE_INPUT, FAULT_NUMERIC, FAULT_SATURATED, compile_program,
                   evaluate, initial_covariance, initial_weights, program)


@dataclass(frozen=True)
class BatchResult:
    metrics: dict  # name -> array (batch,), the keys of hcsynth.simulate.metrics
    faults: np.ndarray  # (batch,)
    kept: dict  # tissue index -> {"F": array, "u": array} for the indices asked to keep


def equilibrium_batch(model: str, params: dict, force: float, iters: int = 60) -> np.ndarray:
    """x_s of every tissue: rhs(x_s, 0) = force, by Newton's method in log x (x stays > 0)."""
    f = RHS[model]
    z = np.log(force / params["K"]) * np.ones(np.broadcast(*params.values()).shape)
    for _ in range(iters):
        x = np.exp(z)
        g = f(params, x, 0.0) - force
        h = 1e-7
        dg = (f(params, x * np.exp(h), 0.0) - f(params, x * np.exp(-h), 0.0)) / (2 * h)
        z = z - g / dg
    return np.exp(z)


def simulate_batch(d, model: str, params: dict, reference: Reference | None = None, duration: float | None = None,
                   keep=()) -> BatchResult:
    """Simulate design ``d`` against tissues ``model`` with parameter arrays ``params``.

    Equal, tissue by tissue, to :func:`hcsynth.simulate.simulate` with that tissue
    (to rounding of the tissue's law; the controller's arithmetic is the same).
    """
    if model in LAG:
        raise ValueError(f"batch simulation supports the algebraic laws, not {model}: use simulate()")
    names = MODEL_PARAMETERS[model]
    p = {k: np.asarray(params[k], dtype=float) for k in names}
    batch = np.broadcast(*p.values()).shape[0]
    sim = d.spec.simulation
    reference = reference or sim.reference
    duration = sim.duration if duration is None else duration
    ts = d.sample_time
    n = int(round(duration / ts))
    kv = d.spec.velocity_damping
    E = np.array(expm(np.array([[0, 1, 0], [0, -kv, 1], [0, 0, 0]], float) * ts))
    (e00, e01, e02), (e10, e11, e12) = E[0], E[1]
    rhs = RHS[model]

    x = equilibrium_batch(model, p, reference.initial)
    v = np.zeros(batch)
    prog = program(d)
    code = compile_program(prog, float)
    cov_code = compile_program(dataclasses.replace(prog, assigns=prog.covariance), float)
    P = {k: np.full(batch, v) for k, v in initial_covariance(d).items()}
    K_stored = {k: np.zeros(batch) for k in prog.gains}
    frozen = np.zeros(batch, dtype=bool)
    lim = d.spec.limits
    faults = np.zeros(batch, dtype=np.int64)
    u = np.zeros(batch)
    state = None
    acc_abs = np.zeros(batch)
    acc = np.zeros(batch)
    acc_sq = np.zeros(batch)
    peak = np.full(batch, -np.inf)
    extreme = np.full(batch, -np.inf)  # max F (step up) or -min F (step down) after the step
    up = reference.final >= reference.initial
    lo, hi = reference.initial, reference.final
    l10, l90 = lo + 0.1 * (hi - lo), lo + 0.9 * (hi - lo)
    t10 = np.full(batch, np.nan)
    t90 = np.full(batch, np.nan)
    pending10 = pending90 = True
    kept = {int(i): {"F": np.empty(n), "u": np.empty(n)} for i in keep}
    F = np.empty(batch)
    for k in range(n):
        t = k * ts
        r = reference.final if t >= reference.step_time else reference.initial
        inside = x > 0.0
        if inside.all():
            F = rhs(p, x, v)
        else:  # never evaluate x^beta at x <= 0
            F = np.where(inside, rhs(p, np.where(inside, x, 1.0), v), 0.0)
        np.maximum(F, 0.0, out=F)
        y = F
        if k == 0:
            state = {f"xa{i}": (y.copy() if w == 1.0 else w * y) for i, w in enumerate(initial_weights(d))}
        env = dict(state)
        if prog.covariance:  # eq. 35, per tissue (a rejected sample keeps its P); frozen at a fixed point
            if frozen.all():
                gains, P_next = K_stored, P
            else:
                cenv = dict(P)
                evaluate(cov_code, cenv, float)
                gains = {g: np.where(frozen, K_stored[g], cenv[g]) for g in prog.gains}
                P_next = {c: np.where(frozen, P[c], cenv[n]) for c, n in zip(prog.cov_state, prog.cov_next)}
            env.update(gains)
        env["y"], env["r"], env["u"] = y, r, u  # r is the same for every tissue
        with np.errstate(all="ignore"):
            evaluate(code, env, float)
        cmd = env[prog.command]
        nxt = [env[name] for name in prog.next_state]
        inputs_ok = np.isfinite(y)  # r is finite by construction
        ok = inputs_ok & np.isfinite(cmd)
        for a in nxt:
            ok &= np.isfinite(a)
        if lim.force_max is not None:
            over_limit = inputs_ok & (y > lim.force_max)
            if over_limit.any():
                faults |= np.where(over_limit, FAULT_FORCE_LIMIT, 0)
        if not ok.all():  # the rare case: sort out the cause, keep those states
            faults |= np.where(inputs_ok, 0, FAULT_NONFINITE_INPUT) | np.where(inputs_ok & ~ok, FAULT_NUMERIC, 0)
        if lim.u_max is not None:
            sat = ok & ((cmd > lim.u_max) | (cmd < -lim.u_max))
            if sat.any():
                faults |= np.where(sat, FAULT_SATURATED, 0)
                cmd = np.clip(cmd, -lim.u_max, lim.u_max)
        if prog.covariance and not frozen.all():
            fixed = np.ones(batch, dtype=bool)
            for c in P:
                fixed &= P_next[c] == P[c]
            frozen |= ok & fixed
            P = {c: np.where(ok, P_next[c], P[c]) for c in P}
            K_stored = {g: np.where(ok, gains[g], K_stored[g]) for g in gains}
        if ok.all():  # the common case: commit everything
            for name, a in zip(prog.state, nxt):
                state[name] = a
            u = cmd
        else:
            for name, a in zip(prog.state, nxt):
                state[name] = np.where(ok, a, state[name])
            u = np.where(ok, cmd, u)
        # metrics of sec. 7, on the fly
        err = F - r
        acc_abs += np.abs(err)
        acc += err
        err *= err
        acc_sq += err
        np.maximum(peak, F, out=peak)
        if t >= reference.step_time:
            np.maximum(extreme, F if up else -F, out=extreme)
            if pending10:
                hit10 = np.isnan(t10) & ((F >= l10) if up else (F <= l10))
                t10[hit10] = t
                pending10 = bool(np.isnan(t10).any())
            if pending90:
                hit90 = np.isnan(t90) & ((F >= l90) if up else (F <= l90))
                t90[hit90] = t
                pending90 = bool(np.isnan(t90).any())
        for i, rec in kept.items():
            rec["F"][k] = F[i]
            rec["u"][k] = u[i]
        # exact ZOH of the axis over the sample, U held
        x, v = e00 * x + e01 * v + e02 * u, e10 * x + e11 * v + e12 * u
    mean = acc / n
    over = (extreme - hi) if up else (extreme + hi)
    metrics = {
        "rise_time_s": t90 - t10,
        "overshoot_n": np.maximum(0.0, over),
        "mfe_n": acc_abs / n,
        "std_n": np.sqrt(np.maximum(acc_sq / n - mean * mean, 0.0)),
        "peak_n": peak,
        "final_error_n": F - r,
    }
    return BatchResult(metrics=metrics, faults=faults, kept=kept)


def table2_tissues(count: int, seed: int = 0) -> dict:
    """Hunt-Crossley tissues drawn around the paper's Table 2 means with its spreads (normal,
    kept positive)."""
    rng = np.random.default_rng(seed)
    draw = {"K": (1732.23, 275.82), "lambda": (41891.57, 1314.90), "beta": (1.23, 0.03)}
    return {k: np.abs(rng.normal(m, s, count)) for k, (m, s) in draw.items()}

"""Many closed loops at once: one controller against a batch of tissues (Monte Carlo).

The controller is the model's program evaluated on numpy arrays, one element per
tissue (:class:`hcsynth.backends.python.PythonController` with ``batch``), with the same
safety rules; the tissues are the same law (:func:`hcsynth.physics.laws.tissue_force`)
on per-tissue parameter arrays, the axis the same exact ZOH, the metrics the same
accumulator (:class:`hcsynth.sim.metrics.Metrics`). Memory stays O(batch) whatever the
duration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..backends.python import PythonController
from ..lower.model import lower
from ..physics.axis import advance, transition
from ..physics.equilibrium import equilibria
from ..physics.laws import LAWS, Contact, tissue_force
from ..spec import Reference
from .metrics import Metrics


@dataclass(frozen=True)
class BatchResult:
    metrics: dict  # name -> array (batch,), the keys of hcsynth.sim.metrics.Metrics.result
    faults: np.ndarray  # (batch,)
    kept: dict  # tissue index -> {"F": array, "u": array} for the indices asked to keep


def simulate_batch(d, model: str, params: dict, reference: Reference | None = None, duration: float | None = None,
                   keep=(), precision: str | None = None) -> BatchResult:
    """Simulate design ``d`` against tissues ``model`` with parameter arrays ``params``.

    Equal, tissue by tissue, to :func:`hcsynth.sim.simulate.simulate` with that tissue
    (the controller's arithmetic is the same; the tissue's law too).
    """
    law = LAWS[model]
    if law.lag:
        raise ValueError(f"batch simulation supports the algebraic laws, not {model}: use simulate()")
    p = {k: np.asarray(params[k], dtype=float) for k in law.parameters}
    batch = np.broadcast(*p.values()).shape[0]
    p = {k: np.broadcast_to(v, (batch,)) for k, v in p.items()}
    sim = d.spec.simulation
    reference = reference or sim.reference
    duration = sim.duration if duration is None else duration
    ts = d.sample_time
    n = int(round(duration / ts))
    contact = Contact(model, p)  # parameter arrays: the law broadcasts over them
    E, e = transition(Contact(model, {k: 1.0 for k in law.parameters}), d.spec.velocity_damping, ts)
    x = equilibria(model, p, reference.initial)
    v = np.zeros(batch)
    ctrl = PythonController(lower(d, precision), batch=batch)
    acc = Metrics(reference, batch)
    kept = {int(i): {"F": np.empty(n), "u": np.empty(n)} for i in keep}
    for k in range(n):
        t = k * ts
        r = reference.final if t >= reference.step_time else reference.initial
        F = tissue_force(contact, x, v)
        if k == 0:
            ctrl.init(F)
        u = ctrl.step(F, r).astype(float)
        acc.add(t, F[None, :], r)
        for i, rec in kept.items():
            rec["F"][k] = F[i]
            rec["u"][k] = u[i]
        # exact ZOH of the axis over the sample, U held
        x, v = advance(E, e, (x, v), u)
    return BatchResult(metrics=acc.result(), faults=np.asarray(ctrl.faults), kept=kept)


def table2_tissues(count: int, seed: int = 0) -> dict:
    """Hunt-Crossley tissues drawn around the paper's Table 2 means with its spreads (normal,
    kept positive)."""
    rng = np.random.default_rng(seed)
    draw = {"K": (1732.23, 275.82), "lambda": (41891.57, 1314.90), "beta": (1.23, 0.03)}
    return {k: np.abs(rng.normal(m, s, count)) for k, (m, s) in draw.items()}

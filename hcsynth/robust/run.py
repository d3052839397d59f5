"""The robustness analysis: every sample's closed loop and linear analysis, in chunks, in
this process or on a Dask cluster, summarized (docs/method.md, "Robustness")."""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..control.design import design
from ..errors import SpecError
from ..sim.metrics import metrics
from ..sim.simulate import simulate
from ..spec import spec_from_dict
from .chunk import ANALYSES, ENGINES, chunks, run_chunk, with_linear
from .cluster import run_on_cluster
from .engine import c_engine_available
from .report import worst_spec
from ..numerics import finite_or_none
from .summary import _concat, measured, summarize, worst_by_keys


@dataclass(frozen=True)
class RobustnessResult:
    """Per-sample arrays (``per_sample``: the drawn parameters, metrics, margins and flags, in
    sample order) and the ``summary`` (probabilities, percentiles, the worst sample)."""

    per_sample: dict
    summary: dict


def robustness(spec, samples: int | None = None, seed: int | None = None, workers: int = 0,
               scheduler: str | None = None, engine: str = "auto", progress=None,
               worst_by: str = "failure", analysis: str = "both",
               linear: RobustnessResult | None = None, worst_reference: bool = True) -> RobustnessResult:
    """Run the spec's robustness analysis (its ``uncertainty:`` block).

    Parameters
    ----------
    spec : Spec
        With an ``uncertainty`` block.
    samples, seed : optional
        Override ``uncertainty.samples`` and ``uncertainty.seed``.
    workers : int
        0: in this process; K > 0: a local Dask cluster of K single-threaded workers.
    scheduler : str, optional
        The address of an existing Dask scheduler (``tcp://host:8786``).
    engine : "auto", "c" or "numpy"
        ``c`` runs the closed loops on the generated controller compiled for the host;
        ``numpy`` on the Python batch; ``auto`` picks ``c`` when a C compiler exists.
    worst_by : str
        How the worst sample is chosen (:func:`worst_index`; one of :func:`hcsynth.robust.summary.worst_by_keys`).
    analysis : "both", "linear" or "simulation"
        ``both``: every sample's closed loop simulated and its linearized loop analysed (verdict
        and margins); ``linear``: the linear analysis alone (no closed loop: the simulation's
        metrics and flags are None in the summary); ``simulation``: the closed loops and the
        linear verdict by eigenvalues, without margins.
    linear : RobustnessResult, optional
        An ``analysis="linear"`` run of the same spec and draws, reused by a ``both`` run instead
        of analysing every loop again (the same numbers; tuning screens on it first).
    worst_reference : bool
        Whether the worst sample's metrics come from the Python reference loop on its plain spec
        (what ``simulate`` on ``--emit-worst``'s spec prints; 6000 steps of Python); False keeps the
        batch's own (tuning, which reads only probabilities and percentiles).

    Returns
    -------
    RobustnessResult

    Examples
    --------
    >>> from hcsynth import load_spec, robustness
    >>> res = robustness(load_spec("examples/robust-hc-p5.yaml"), samples=4, engine="numpy")
    >>> res.summary["samples"], sorted(res.summary["metrics"])[:3]
    (4, ['delay_margin_samples', 'disk_alpha', 'gain_margin_db'])
    """
    if worst_by not in worst_by_keys():
        raise SpecError("<arguments>", "worst_by", repr(worst_by), "one of " + ", ".join(worst_by_keys()))
    if analysis not in ANALYSES:
        raise SpecError("<arguments>", "analysis", repr(analysis), "one of " + ", ".join(ANALYSES))
    if not measured(worst_by, analysis):
        raise SpecError("<arguments>", "worst_by", repr(worst_by), f"a key that --analysis {analysis} measures: "
                        + ", ".join(k for k in worst_by_keys() if measured(k, analysis)))
    if engine not in ENGINES:
        raise SpecError("<arguments>", "engine", repr(engine), "one of " + ", ".join(ENGINES))
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise SpecError("<arguments>", "workers", repr(workers), "an integer >= 0 (0: in this process)")
    if spec.uncertainty is None:
        raise SpecError(spec.source, "uncertainty", "nothing (missing)",
                        "an uncertainty: block (docs/spec.md) to run the robustness analysis")
    given = {k: v for k, v in (("samples", samples), ("seed", seed)) if v is not None}
    if given:  # validated as the spec's own uncertainty block would be (the error names the field)
        spec = spec.replace(uncertainty=given)
    unc = spec.uncertainty
    if engine == "auto":
        engine = "c" if c_engine_available() else "numpy"
    reuse = linear is not None and analysis == "both"
    if reuse and (linear.summary.get("analysis") != "linear" or linear.summary.get("samples") != unc.samples
                  or linear.summary.get("seed") != unc.seed):
        raise SpecError("<arguments>", "linear", "a run of other draws or analysis",
                        "an analysis='linear' run of the same spec, samples and seed")
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    if workers or scheduler:
        parts, workers = run_on_cluster(spec, unc.samples, workers, scheduler, engine, say, linear=not reuse,
                                        analysis=analysis)
    else:
        parts = []
        ranges = chunks(unc.samples, 0)  # in this process: chunks as large as MAX_CHUNK (no task to balance)
        for k, (a, b) in enumerate(ranges, 1):
            parts.append(run_chunk(spec, a, b, engine, linear=not reuse, analysis=analysis))
            say(f"robustness: {b}/{unc.samples} samples ({k}/{len(ranges)} chunks)")
    per = _concat(parts)
    if reuse:
        per = with_linear(per, linear.per_sample)
    summary = summarize(spec, per, engine, workers, time.perf_counter() - t0, worst_by, analysis)
    if analysis != "linear" and worst_reference:  # a linear run simulates nothing, not even its worst sample
        summary["worst"]["metrics"].update(_reference_metrics(spec, summary))
    summary["seconds"] = time.perf_counter() - t0
    return RobustnessResult(per_sample=per, summary=summary)


def _reference_metrics(spec, summary: dict) -> dict:
    """The worst sample's metrics from the Python reference loop on its plain spec (the one
    --emit-worst writes), so that ``hcsynth simulate`` on that spec prints these numbers."""
    w = spec_from_dict(worst_spec(spec, summary), source=spec.source)
    return {k: finite_or_none(v)
            for k, v in metrics(simulate(design(w)), w.simulation.reference).items()}

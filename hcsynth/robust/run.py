"""The robustness analysis: every sample's closed loop and linear analysis, in chunks, in
this process or on a Dask cluster, summarized (docs/method.md, "Robustness").

Chunks are ranges of sample indices; every sample's numbers depend on (seed, index)
alone, so the result is the same whatever the chunking, the workers or their order.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import SpecError
from ..physics.laws import MODEL_PARAMETERS
from .analysis import KEYS as LINEAR_KEYS
from .analysis import linear_analysis
from .sampling import draw_samples, noise_seeds, sensor_noise

METRIC_KEYS = ("rise_time_s", "overshoot_n", "mfe_n", "std_n", "peak_n", "final_error_n")
SUMMARY_METRICS = ("rise_time_s", "overshoot_n", "mfe_n", "std_n", "gain_margin_db", "gain_margin_low_db",
                   "phase_margin_deg", "delay_margin_samples")
FLAGS = ("unstable", "contact_loss", "force_limit", "saturated", "overshoot")
ENGINES = ("auto", "c", "numpy")


@dataclass(frozen=True)
class RobustnessResult:
    """Per-sample arrays (``per_sample``: the drawn parameters, metrics, margins and flags, in
    sample order) and the ``summary`` (probabilities, percentiles, the worst sample)."""

    per_sample: dict
    summary: dict


def _damping_exponent(spec) -> str:
    """The damping exponent of a parametric tissue (a population's members carry their own)."""
    tis = spec.simulation.tissue
    return tis.damping_exponent if spec.uncertainty.tissue_model == tis.model else "beta"


def run_chunk(spec, start: int, stop: int, engine: str = "numpy", linear: bool = True) -> dict:
    """The per-sample results of samples start..stop-1 (arrays in index order); without
    ``linear`` the closed loops only (benchmarks), the margins NaN and every loop counted
    linearly stable."""
    from ..control.design import design
    from ..sim.batch import Lanes, run_lanes

    d = _design_cache(spec, design)
    unc = spec.uncertainty
    samples = draw_samples(unc, np.arange(start, stop), _damping_exponent(spec))
    n = len(samples)
    steps = int(round(spec.simulation.duration / spec.sample_time))
    out = {k: np.full(n, np.nan) for k in METRIC_KEYS}
    flags = {k: np.zeros(n, dtype=bool) for k in ("diverged", "contact_loss", "force_limit", "saturated")}
    faults = np.zeros(n, dtype=np.int64)
    seeds = noise_seeds(unc.seed, samples.index)
    for model, de, sel in samples.groups():
        params = {k: samples.tissue[k][sel] for k in MODEL_PARAMETERS[str(model)]}
        noisy = bool(np.any(samples.noise_std[sel] > 0))
        lanes = Lanes(model=str(model), params=params, final=samples.final[sel], gain=samples.gain[sel],
                      velocity_damping=samples.velocity_damping[sel], delay=samples.delay_samples[sel],
                      bias=samples.bias[sel], noise_std=samples.noise_std[sel],
                      noise=(lambda k, s=seeds[sel]: sensor_noise(s, k)) if noisy else None,
                      damping_exponent=de)
        if engine == "c":
            from .engine import run_lanes_c

            res = run_lanes_c(d, lanes, steps)
        else:
            res = run_lanes(d, lanes)
        for k in METRIC_KEYS:
            out[k][sel] = res.metrics[k]
        for k in flags:
            flags[k][sel] = res.flags[k]
        faults[sel] = res.faults
    lin = linear_analysis(d, samples) if linear else {"linear_stable": np.ones(n, dtype=bool),
                                                       "spectral_radius": np.full(n, np.nan),
                                                       "x_s_m": np.full(n, np.nan),
                                                       **{k: np.full(n, np.nan) for k in LINEAR_KEYS}}
    threshold = (np.full(n, unc.overshoot_n) if unc.overshoot_n is not None
                 else 0.1 * np.abs(samples.final - spec.simulation.reference.initial))
    result = {"index": samples.index, **{f"tissue.{k}": v for k, v in samples.tissue.items()},
              "tissue_model": samples.tissue_model, "damping_exponent": np.asarray(samples.damping_exponent),
              "robot_gain": samples.gain,
              "velocity_damping": samples.velocity_damping, "delay_samples": samples.delay_samples,
              "noise_std": samples.noise_std, "sensor_bias": samples.bias, "final_n": samples.final,
              **out, **{k: lin[k] for k in LINEAR_KEYS}, "linear_stable": lin["linear_stable"],
              "spectral_radius": lin["spectral_radius"],
              "x_s_m": lin["x_s_m"], "indentation_max_m": samples.indentation_max,
              "extrapolated": lin["x_s_m"] > samples.indentation_max,
              "diverged": flags["diverged"], "contact_loss": flags["contact_loss"],
              "force_limit": flags["force_limit"], "saturated": flags["saturated"],
              "overshoot": out["overshoot_n"] > threshold, "faults": faults}
    result["unstable"] = ~lin["linear_stable"] | flags["diverged"]
    return result


_DESIGNS: dict = {}


def _design_cache(spec, design):
    key = spec.sha256()
    if key not in _DESIGNS:
        _DESIGNS.clear()
        _DESIGNS[key] = design(spec)
    return _DESIGNS[key]


def chunks(samples: int, workers: int) -> list[tuple[int, int]]:
    """Ranges of sample indices: enough chunks to balance the workers, each at most 2048."""
    size = max(1, min(2048, math.ceil(samples / max(1, 4 * workers))))
    return [(a, min(a + size, samples)) for a in range(0, samples, size)]


def _concat(parts: list[dict]) -> dict:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _stats(values: np.ndarray) -> dict:
    v = values[np.isfinite(values)]
    if len(v) == 0:
        return {"p5": None, "p50": None, "p95": None, "min": None, "max": None, "count": 0}
    p5, p50, p95 = (float(x) for x in np.percentile(v, [5, 50, 95]))
    return {"p5": p5, "p50": p50, "p95": p95, "min": float(v.min()), "max": float(v.max()), "count": int(len(v))}


WORST_BY = ("failure", "spectral_radius", "mfe_n", "overshoot_n", "peak_n", "phase_margin_deg", "gain_margin_db",
            "gain_margin_low_db", "delay_margin_samples")
WORST_LARGEST = ("spectral_radius", "mfe_n", "overshoot_n", "peak_n")  # the others: the smallest is the worst


def worst_index(per: dict, by: str = "failure") -> int:
    """The worst sample. ``failure`` (default): failures first — linearly unstable samples by
    spectral radius (largest first), then samples whose simulation diverged, then the
    smallest phase margin, then the largest MFE; any other key of :data:`WORST_BY`: the
    largest (spectral radius, MFE, overshoot, peak) or smallest (margins) value, a
    non-finite value last. Ties: the lowest index."""
    n = len(per["index"])

    def fin(v, fill):
        v = np.asarray(v, dtype=float)
        return np.where(np.isfinite(v), v, fill)

    if by == "failure":
        lin_unstable = ~per["linear_stable"]
        keys = (np.arange(n),  # np.lexsort: the last key is the primary one
                -fin(per["mfe_n"], np.inf),
                fin(per["phase_margin_deg"], np.inf),
                np.where(lin_unstable, -fin(per["spectral_radius"], np.inf), 0.0),
                ~per["diverged"],
                ~lin_unstable)
    elif by in WORST_LARGEST:
        keys = (np.arange(n), -fin(per[by], -np.inf))
    else:
        keys = (np.arange(n), fin(per[by], np.inf))
    return int(np.lexsort(keys)[0])


def _disagree(per: dict) -> dict:
    """Samples whose linear verdict and simulation disagree: linearly unstable loops that did
    not diverge within the run (the growth may start later), and linearly stable ones that
    diverged (the nonlinear tissue, saturation or contact loss)."""
    lin_unstable = ~per["linear_stable"]
    return {"linear_unstable_not_diverged": int(np.count_nonzero(lin_unstable & ~per["diverged"])),
            "diverged_linear_stable": int(np.count_nonzero(per["linear_stable"] & per["diverged"]))}


def summarize(spec, per: dict, engine: str, workers: int, seconds: float, worst_by: str = "failure") -> dict:
    n = len(per["index"])
    stable = ~per["unstable"]
    metrics = {k: _stats(np.where(stable, per[k], np.nan)) for k in SUMMARY_METRICS}
    w = worst_index(per, worst_by)
    worst_params = {"tissue": {"model": str(per["tissue_model"][w]),
                               **{k: float(per[f"tissue.{k}"][w])
                                  for k in MODEL_PARAMETERS[str(per["tissue_model"][w])]},
                               **({"damping_exponent": str(per["damping_exponent"][w])}
                                  if str(per["damping_exponent"][w]) != "beta" else {})},
                    "robot_gain": float(per["robot_gain"][w]), "velocity_damping": float(per["velocity_damping"][w]),
                    "delay_samples": int(per["delay_samples"][w]), "noise_std": float(per["noise_std"][w]),
                    "sensor_bias": float(per["sensor_bias"][w]), "final_n": float(per["final_n"][w])}
    worst_metrics = {k: _num(per[k][w]) for k in METRIC_KEYS + LINEAR_KEYS + ("spectral_radius",)}
    worst_metrics.update({k: bool(per[k][w]) for k in FLAGS + ("linear_stable", "diverged")})
    return {
        "spec": spec.name,
        "p_unstable": float(np.mean(per["unstable"])),
        "p_contact_loss": float(np.mean(per["contact_loss"])),
        "p_force_limit": float(np.mean(per["force_limit"])),
        "p_saturated": float(np.mean(per["saturated"])),
        "p_overshoot": float(np.mean(per["overshoot"])),
        "n_extrapolated": int(np.count_nonzero(per["extrapolated"])),
        "overshoot_threshold_n": spec.uncertainty.overshoot_n,
        "metrics": metrics,
        "worst": {"index": int(per["index"][w]), "by": worst_by, "parameters": worst_params, "metrics": worst_metrics,
                  "verdicts_disagree": bool(per["linear_stable"][w] == per["diverged"][w])},
        "disagreements": _disagree(per),
        "samples": n, "seed": spec.uncertainty.seed, "engine": engine, "workers": workers,
        "duration_s": spec.simulation.duration,
        "seconds": seconds,
    }


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def robustness(spec, samples: int | None = None, seed: int | None = None, workers: int = 0,
               scheduler: str | None = None, engine: str = "auto", progress=None,
               worst_by: str = "failure") -> RobustnessResult:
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
        How the worst sample is chosen (:func:`worst_index`; one of :data:`WORST_BY`).

    Returns
    -------
    RobustnessResult

    Examples
    --------
    >>> from hcsynth import load_spec, robustness
    >>> res = robustness(load_spec("examples/robust-hc-p5.yaml"), samples=4, engine="numpy")
    >>> sorted(res.summary)[:3], res.summary["samples"]
    (['engine', 'metrics', 'overshoot_threshold_n'], 4)
    """
    import dataclasses

    if worst_by not in WORST_BY:
        raise SpecError("<arguments>", "worst_by", repr(worst_by), "one of " + ", ".join(WORST_BY))
    if spec.uncertainty is None:
        raise SpecError(spec.source, "uncertainty", "nothing (missing)",
                        "an uncertainty: block (docs/spec.md) to run the robustness analysis")
    unc = dataclasses.replace(spec.uncertainty, **({"samples": samples} if samples is not None else {}),
                              **({"seed": seed} if seed is not None else {}))
    spec = dataclasses.replace(spec, uncertainty=unc)
    if engine == "auto":
        from .engine import c_engine_available

        engine = "c" if c_engine_available() else "numpy"
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    if workers or scheduler:
        from .cluster import run_on_cluster

        parts, workers = run_on_cluster(spec, unc.samples, workers, scheduler, engine, say)
    else:
        parts = []
        ranges = chunks(unc.samples, 1)
        for k, (a, b) in enumerate(ranges, 1):
            parts.append(run_chunk(spec, a, b, engine))
            say(f"robustness: {b}/{unc.samples} samples ({k}/{len(ranges)} chunks)")
    per = _concat(parts)
    summary = summarize(spec, per, engine, workers, time.perf_counter() - t0, worst_by)
    summary["worst"]["metrics"].update(_reference_metrics(spec, summary))
    summary["seconds"] = time.perf_counter() - t0
    return RobustnessResult(per_sample=per, summary=summary)


def _reference_metrics(spec, summary: dict) -> dict:
    """The worst sample's metrics from the Python reference loop on its plain spec (the one
    --emit-worst writes), so that ``hcsynth simulate`` on that spec prints these numbers."""
    from ..control.design import design
    from ..sim.metrics import metrics
    from ..sim.simulate import simulate
    from ..spec import spec_from_dict
    from .report import worst_spec

    w = spec_from_dict(worst_spec(spec, summary), source=spec.source)
    return {k: _num(v) if v is not None else None
            for k, v in metrics(simulate(design(w)), w.simulation.reference).items()}

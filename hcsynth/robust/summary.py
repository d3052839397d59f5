"""The summary of a robustness run: probabilities, percentiles over the stable samples, the
worst sample and the disagreements between the linear verdict and the simulation."""

from __future__ import annotations

import numpy as np

from ..analysis.true_loop import margin_keys
from ..control.margins import FIGURES
from ..errors import SpecError
from ..numerics import finite_or_none
from ..physics.laws import MODEL_PARAMETERS
from .chunk import METRIC_KEYS, SIMULATED

SUMMARY_METRICS = ("rise_time_s", "overshoot_n", "mfe_n", "std_n", "gain_margin_db", "gain_margin_low_db",
                   "phase_margin_deg", "delay_margin_samples", "disk_alpha", "hold_rms_error_n")


def summary_metrics() -> tuple[str, ...]:
    """The metrics the summary gives percentiles of: SUMMARY_METRICS and every registered margin."""
    return SUMMARY_METRICS + tuple(FIGURES)
FLAGS = ("unstable", "contact_loss", "force_limit", "saturated", "overshoot")
PROBABILITIES = tuple(f"p_{f}" for f in FLAGS)  # the summary's probability of each flag


def measured(key: str, analysis: str = "both") -> bool:
    """Whether ``robustness --analysis`` ``analysis`` measures ``key`` (a flag, a metric, a
    margin or ``p_<flag>``): the linear analysis runs no closed loop, the simulation no margins."""
    key = key[2:] if key.startswith("p_") else key
    if analysis == "linear":
        return key not in SIMULATED
    if analysis == "simulation":
        return key not in margin_keys()
    return True


def _concat(parts: list[dict]) -> dict:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _stats(values: np.ndarray) -> dict:
    v = values[np.isfinite(values)]
    if len(v) == 0:
        return {"p5": None, "p50": None, "p95": None, "min": None, "max": None, "count": 0}
    p5, p50, p95 = (float(x) for x in np.percentile(v, [5, 50, 95]))
    return {"p5": p5, "p50": p50, "p95": p95, "min": float(v.min()), "max": float(v.max()), "count": int(len(v))}


WORST_BY = ("failure", "spectral_radius", "mfe_n", "overshoot_n", "peak_n", "phase_margin_deg", "gain_margin_db",
            "gain_margin_low_db", "delay_margin_samples", "disk_alpha")
WORST_LARGEST = ("spectral_radius", "mfe_n", "overshoot_n", "peak_n")  # the others: the smallest is the worst


def worst_by_keys() -> tuple[str, ...]:
    """What ``--worst-by`` accepts: WORST_BY and every registered margin."""
    return WORST_BY + tuple(FIGURES)


def _largest_is_worst(by: str) -> bool:
    return by in WORST_LARGEST or (by in FIGURES and not FIGURES[by].smaller_is_worse)


def worst_index(per: dict, by: str = "failure") -> int:
    """The worst sample. ``failure`` (default): failures first — linearly unstable samples by
    spectral radius (largest first), then samples whose simulation diverged, then the
    smallest phase margin, then the largest MFE; any other key of :func:`worst_by_keys`: the
    largest (spectral radius, MFE, overshoot, peak) or smallest (margins) value, a
    non-finite value last. Ties: the lowest index."""
    n = len(per["index"])

    def fin(v, fill):
        v = np.asarray(v, dtype=float)
        return np.where(np.isfinite(v), v, fill)

    invalid = per["invalid"] if "invalid" in per else np.zeros(n, dtype=bool)  # never the worst: not run
    if by == "failure":
        lin_unstable = ~per["linear_stable"]
        keys = (np.arange(n),  # np.lexsort: the last key is the primary one
                -fin(per["mfe_n"], np.inf),
                fin(per["phase_margin_deg"], np.inf),
                np.where(lin_unstable, -fin(per["spectral_radius"], np.inf), 0.0),
                ~per["diverged"],
                ~lin_unstable,
                invalid)
    elif _largest_is_worst(by):
        keys = (np.arange(n), -fin(per[by], -np.inf), invalid)
    else:
        keys = (np.arange(n), fin(per[by], np.inf), invalid)
    return int(np.lexsort(keys)[0])


def _disagree(per: dict) -> dict:
    """Samples whose linear verdict and simulation disagree: linearly unstable loops that did
    not diverge within the run (the growth may start later), and linearly stable ones that
    diverged (the nonlinear tissue, saturation or contact loss)."""
    lin_unstable = ~per["linear_stable"]
    return {"linear_unstable_not_diverged": int(np.count_nonzero(lin_unstable & ~per["diverged"])),
            "diverged_linear_stable": int(np.count_nonzero(per["linear_stable"] & per["diverged"]))}


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) two-sided confidence interval of a probability seen k times
    in n samples: with 0 of n the upper bound is 1 - (alpha/2)^(1/n) (0.84 for n = 1)."""
    from scipy.stats import beta

    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def summarize(spec, per: dict, engine: str, workers: int, seconds: float, worst_by: str = "failure",
              analysis: str = "both") -> dict:
    """The summary; what ``analysis`` does not measure (:func:`measured`) is None."""
    n = len(per["index"])
    valid = ~per["invalid"]
    if not valid.any():
        raise SpecError(spec.source, "uncertainty", f"{n} samples, none with an equilibrium at both references "
                        "(every drawn tissue is out of its law's range)", "distributions within the laws' ranges")
    stable = ~per["unstable"] & valid
    metrics = {k: _stats(np.where(stable, per[k], np.nan)) for k in summary_metrics()}
    w = worst_index(per, worst_by)
    worst_params = {"tissue": {"model": str(per["tissue_model"][w]),
                               **{k: float(per[f"tissue.{k}"][w])
                                  for k in MODEL_PARAMETERS[str(per["tissue_model"][w])]},
                               **({"damping_exponent": str(per["damping_exponent"][w])}
                                  if str(per["damping_exponent"][w]) != "beta" else {})},
                    "robot_gain": float(per["robot_gain"][w]), "velocity_damping": float(per["velocity_damping"][w]),
                    "delay_samples": int(per["delay_samples"][w]), "noise_std": float(per["noise_std"][w]),
                    "sensor_bias": float(per["sensor_bias"][w]), "final_n": float(per["final_n"][w]),
                    "surface_frequency_scale": float(per["surface_frequency_scale"][w]),
                    "surface_amplitude_scale": float(per["surface_amplitude_scale"][w])}
    worst_metrics = {k: finite_or_none(per[k][w]) for k in METRIC_KEYS + margin_keys() + ("spectral_radius",)}
    worst_metrics.update({k: bool(per[k][w]) if measured(k, analysis) else None
                          for k in FLAGS + ("linear_stable", "diverged")})
    flags = [f for f in FLAGS if measured(f, analysis)]
    return {
        "spec": spec.name,
        "analysis": analysis,
        **{f"p_{f}": float(np.mean(per[f][valid])) if f in flags else None for f in FLAGS},
        "confidence_95": {f"p_{f}": list(clopper_pearson(int(np.count_nonzero(per[f][valid])),
                                                         int(np.count_nonzero(valid)))) if f in flags else None
                          for f in FLAGS},
        "n_extrapolated": int(np.count_nonzero(per["extrapolated"])),
        "n_invalid": int(np.count_nonzero(per["invalid"])),
        "overshoot_threshold_n": spec.uncertainty.overshoot_n,
        "metrics": metrics,
        "worst": {"index": int(per["index"][w]), "by": worst_by, "parameters": worst_params, "metrics": worst_metrics,
                  "verdicts_disagree": bool(per["linear_stable"][w] == per["diverged"][w]) if analysis == "both" else False},
        "disagreements": _disagree(per) if analysis == "both" else None,
        "samples": n, "seed": spec.uncertainty.seed, "engine": engine, "workers": workers,
        "duration_s": spec.simulation.duration,
        "surface_moving": spec.simulation.surface.moving,
        "seconds": seconds,
    }



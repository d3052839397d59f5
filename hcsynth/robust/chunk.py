"""One chunk of a robustness run: samples start..stop-1 drawn, their closed loops run (the C
engine or the numpy batch) and their true loops analysed (docs/method.md, "Robustness").

Chunks are ranges of sample indices; every sample's numbers depend on (seed, index) alone, so
the result is the same whatever the chunking, the workers or their order.
"""

from __future__ import annotations

import math

import numpy as np

from ..analysis.true_loop import margin_keys
from ..analysis.true_loop import linear_analysis
from ..analysis import design_of
from ..physics.equilibrium import equilibria
from ..physics.laws import MODEL_PARAMETERS
from ..rng import SensorNoise, noise_seeds
from ..sim.batch import Lanes, run_lanes
from ..spec import Dist
from .engine import run_lanes_c
from .sampling import draw_samples

METRIC_KEYS = ("rise_time_s", "overshoot_n", "mfe_n", "std_n", "peak_n", "final_error_n", "hold_rms_error_n",
               "hold_max_error_n")
ENGINES = ("auto", "c", "numpy")


def _damping_exponent(spec) -> str:
    """The damping exponent of a parametric tissue (a population's members carry their own)."""
    tis = spec.simulation.tissue
    return tis.damping_exponent if spec.uncertainty.tissue_model == tis.model else "beta"


#: what ``robustness --analysis`` runs: the closed-loop simulations, the linear analysis with
#: its margins, or the simulations with the linear verdict alone (eigenvalues, no margins)
ANALYSES = ("both", "linear", "simulation")
SIMULATED = METRIC_KEYS + ("diverged", "contact_loss", "force_limit", "saturated", "overshoot")  # only by simulation


def run_chunk(spec, start: int, stop: int, engine: str = "numpy", linear: bool = True,
              analysis: str = "both") -> dict:
    """The per-sample results of samples start..stop-1 (arrays in index order). ``analysis``
    (:data:`ANALYSES`): ``linear`` runs no closed loop (the keys of :data:`SIMULATED` NaN or
    False), ``simulation`` no margins (NaN; the verdict and spectral radius by eigenvalues);
    without ``linear`` the closed loops only (benchmarks), the margins NaN and every loop
    counted linearly stable."""
    d = design_of(spec)
    unc = spec.uncertainty
    samples = draw_samples(unc, np.arange(start, stop), _damping_exponent(spec))
    n = len(samples)
    valid = valid_samples(samples, spec.simulation.reference.initial)
    ok = np.nonzero(valid)[0]
    steps = int(round(spec.simulation.duration / spec.sample_time))
    out = {k: np.full(n, np.nan) for k in METRIC_KEYS}
    flags = {k: np.zeros(n, dtype=bool) for k in ("diverged", "contact_loss", "force_limit", "saturated")}
    faults = np.zeros(n, dtype=np.int64)
    seeds = noise_seeds(unc.seed, samples.index)
    for model, de, pos in samples.groups(ok if analysis != "linear" else ok[:0]):
        sel = ok[pos]
        params = {k: samples.tissue[k][sel] for k in MODEL_PARAMETERS[str(model)]}
        noisy = bool(np.any(samples.noise_std[sel] > 0))
        lanes = Lanes(model=str(model), params=params, final=samples.final[sel], gain=samples.gain[sel],
                      velocity_damping=samples.velocity_damping[sel], delay=samples.delay_samples[sel],
                      bias=samples.bias[sel], noise_std=samples.noise_std[sel],
                      noise=SensorNoise(seeds[sel]) if noisy else None,
                      damping_exponent=de, **_surface_scales(unc, samples, sel))
        if engine == "c":
            res = run_lanes_c(d, lanes, steps)
        else:
            res = run_lanes(d, lanes)
        for k in METRIC_KEYS:
            out[k][sel] = res.metrics[k]
        for k in flags:
            flags[k][sel] = res.flags[k]
        faults[sel] = res.faults
    lin = {"linear_stable": np.ones(n, dtype=bool), "spectral_radius": np.full(n, np.nan),
           "x_s_m": np.full(n, np.nan), **{k: np.full(n, np.nan) for k in margin_keys()}}
    if linear and len(ok):
        part = linear_analysis(d, samples, rows=ok, margins=analysis != "simulation")
        for k, v in part.items():
            lin[k][ok] = v
    initial = spec.simulation.reference.initial
    threshold = (np.full(n, unc.overshoot_n) if unc.overshoot_n is not None  # 10 % of the step, and never a
                 else np.maximum(0.1 * np.abs(samples.final - initial),  # rounding-level excursion
                                 OVERSHOOT_FLOOR * np.maximum(np.abs(samples.final), abs(initial))))
    result = {"index": samples.index, **{f"tissue.{k}": v for k, v in samples.tissue.items()},
              "tissue_model": samples.tissue_model, "damping_exponent": np.asarray(samples.damping_exponent),
              "robot_gain": samples.gain,
              "velocity_damping": samples.velocity_damping, "delay_samples": samples.delay_samples,
              "noise_std": samples.noise_std, "sensor_bias": samples.bias, "final_n": samples.final,
              "surface_frequency_scale": samples.surface_frequency, "surface_amplitude_scale": samples.surface_amplitude,
              **out, **{k: lin[k] for k in margin_keys()}, "linear_stable": lin["linear_stable"],
              "spectral_radius": lin["spectral_radius"],
              "x_s_m": lin["x_s_m"], "indentation_max_m": samples.indentation_max,
              "extrapolated": lin["x_s_m"] > samples.indentation_max,
              "diverged": flags["diverged"], "contact_loss": flags["contact_loss"],
              "force_limit": flags["force_limit"], "saturated": flags["saturated"],
              "overshoot": out["overshoot_n"] > threshold, "faults": faults, "invalid": ~valid}
    result["unstable"] = _unstable(result)
    return result


def _surface_scales(unc, samples, sel) -> dict:
    """The drawn scales of the surface's sinusoids (uncertainty.surface), when any is drawn."""
    if unc.surface_frequency == unc.surface_amplitude == Dist("fixed", 1.0):
        return {}
    return {"surface_frequency": samples.surface_frequency[sel], "surface_amplitude": samples.surface_amplitude[sel]}


def linear_keys() -> tuple[str, ...]:
    """The per-sample keys the linear analysis gives (the rest come from the draws and the closed loops)."""
    return margin_keys() + ("linear_stable", "spectral_radius", "x_s_m", "extrapolated")


def _unstable(result: dict) -> np.ndarray:
    """A valid sample is unstable when its linear verdict or its simulation says so."""
    return (~result["linear_stable"] | result["diverged"]) & ~result["invalid"]


def with_linear(simulated: dict, linear: dict) -> dict:
    """A ``both`` run's per-sample results from the closed loops of a run without linear analysis
    (``linear=False``) and the ``linear`` analysis of the same draws."""
    if not np.array_equal(simulated["index"], linear["index"]):
        raise ValueError("the two runs are not of the same draws")
    out = {**simulated, **{k: linear[k] for k in linear_keys()}}
    out["unstable"] = _unstable(out)
    return out


OVERSHOOT_FLOOR = 1e-6  # relative to the force: below it an "overshoot" is rounding (a step of zero)
MAX_INDENTATION_M = 1.0  # a drawn tissue pressed deeper than this at its set-point is out of any law's range


def valid_samples(samples, initial: float) -> np.ndarray:
    """Which samples can be run: their tissue has an equilibrium at the initial reference and at
    its set-point (at most MAX_INDENTATION_M deep) with finite parameters. Draws outside a law's
    range (a beta of 0.05, K = 1e308, a set-point of 1e-300 N) are not run but counted
    (``invalid``, the summary's ``n_invalid``)."""
    valid = np.ones(len(samples), dtype=bool)
    for model, de, sel in samples.groups():
        params = {k: samples.tissue[k][sel] for k in MODEL_PARAMETERS[str(model)]}
        finite = np.all([np.isfinite(v) & (v > 0) for v in params.values()], axis=0)
        with np.errstate(all="ignore"):
            x0 = equilibria(str(model), params, np.full(len(sel), float(initial)), de, strict=False)
            xs = equilibria(str(model), params, samples.final[sel], de, strict=False)
        valid[sel] = finite & np.isfinite(x0) & np.isfinite(xs) & (xs <= MAX_INDENTATION_M) & (x0 <= MAX_INDENTATION_M)
    return valid


MIN_CHUNK = 64  # samples: the fewest a task holds whatever a sample costs
MAX_CHUNK = 2048  # samples: a chunk's arrays stay small and the progress moves
TASK_S = 0.05  # a task's least work: Dask's own ~3 ms a task (bench, section 5) stays near 5 % of it
LINEAR_S = 30e-6  # a sample's linear analysis (bench, section 6: the estimate the chunk size is chosen from)
LOOP_STEP_S = {"c": 7e-9, "numpy": 120e-9}  # a closed loop's sample on each engine (bench, section 5)


def least_chunk(spec, engine: str, analysis: str = "both") -> int:
    """The fewest samples a Dask task of ``spec``'s robustness run should hold: TASK_S of work
    at the estimated cost of a sample (its linear analysis and its closed loop, as ``analysis``
    runs them; ``engine`` its closed loops), within MIN_CHUNK to MAX_CHUNK. How chunks are cut
    never changes a result (tests)."""
    steps = spec.simulation.duration / spec.sample_time
    cost = ((LINEAR_S if analysis != "simulation" else 0.0)
            + (steps * LOOP_STEP_S.get(engine, LOOP_STEP_S["numpy"]) if analysis != "linear" else 0.0))
    return int(min(MAX_CHUNK, max(MIN_CHUNK, math.ceil(TASK_S / cost)))) if cost > 0 else MIN_CHUNK


def chunks(samples: int, workers: int, least: int = MIN_CHUNK) -> list[tuple[int, int]]:
    """Ranges of sample indices: about four chunks a worker to balance them, each of ``least``
    (:func:`least_chunk`: so that Dask's per-task overhead stays a small part of a task) to
    MAX_CHUNK samples."""
    size = max(1, min(MAX_CHUNK, max(least, math.ceil(samples / max(1, 4 * workers)))))
    return [(a, min(a + size, samples)) for a in range(0, samples, size)]

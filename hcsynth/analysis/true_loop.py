"""The true loop: the true tissue linearized at the set-point, on the true axis, with the true
robot gain and loop delay, closed by the designed controller (docs/method.md, "Robustness"),
for the spec's simulation or for each of many drawn samples, and its linear analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.margins import FIGURES, Loops, margin_arrays
from ..control.plant import discrete_plants
from ..physics.laws import MODEL_PARAMETERS
from ..physics.linearize import linearize_batch
from .eigen import eigvals
from .schedule import frozen_compensators


@dataclass(frozen=True)
class Samples:
    """True loops, one per ``index`` (arrays of the same length): the tissue, the robot, the
    sensor and the set-point of each (a robustness run's drawn samples, or one simulation)."""

    index: np.ndarray
    tissue_model: np.ndarray  # the law of each sample (str array)
    tissue: dict  # parameter name -> array (NaN where a sample's law has no such parameter)
    damping_exponent: np.ndarray  # the Hunt-Crossley damping exponent of each sample (str array)
    gain: np.ndarray
    velocity_damping: np.ndarray
    delay_samples: np.ndarray  # int
    noise_std: np.ndarray
    bias: np.ndarray
    final: np.ndarray
    indentation_max: np.ndarray | None = None  # the sample's tissue's measured range [m] (NaN: not known)
    surface_frequency: np.ndarray | None = None  # uncertainty.surface: the scales of the surface's sinusoids
    surface_amplitude: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.index)

    def groups(self, rows: np.ndarray | None = None):
        """(law, damping exponent, positions in ``rows``) of each distinct tissue law among the
        samples ``rows`` (default all): every batch runs one law."""
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        models, des = self.tissue_model[rows], np.asarray(self.damping_exponent)[rows]
        for model, de in sorted(set(zip(models.tolist(), des.tolist()))):
            yield model, de, np.nonzero((models == model) & (des == de))[0]


#: the margins a drawn loop is analysed for, read off its MarginArrays (NaN: undefined)
MARGIN_OF = {"gain_margin_db": lambda a: a.gain_margin_db, "gain_margin_low_db": lambda a: a.gain_margin_low_db,
             "phase_margin_deg": lambda a: a.phase_margin_deg, "delay_margin_samples": lambda a: a.delay_margin_samples,
             "disk_alpha": lambda a: a.disk_alpha}
MARGIN_KEYS = tuple(MARGIN_OF)


def margin_keys() -> tuple[str, ...]:
    """The per-sample margins: the built-in ones (MARGIN_KEYS) and every registered figure."""
    return MARGIN_KEYS + tuple(FIGURES)
POINTS = 300  # frequency grid of the per-sample margins (docs/method.md, "Margins": crossovers refined by a root search)


def linear_analysis(d, samples, rows: np.ndarray | None = None, margins: bool = True) -> dict:
    """Per sample: ``linear_stable`` (every closed-loop pole inside |z| < 1), the
    ``spectral_radius``, the equilibrium indentation ``x_s_m`` at its set-point and the margins
    of :func:`margin_keys` (NaN where undefined: an unstable loop, no lower gain limit, no crossover;
    all NaN without ``margins``: the verdict and the spectral radius only)."""
    keys = margin_keys()
    rows = np.arange(len(samples)) if rows is None else rows
    out = {"linear_stable": np.zeros(len(rows), dtype=bool), "spectral_radius": np.full(len(rows), np.nan),
           "x_s_m": np.full(len(rows), np.nan),
           **{k: np.full(len(rows), np.nan) for k in keys}}
    ref = d.loop()
    for model, de, sel in samples.groups(rows):
        idx = rows[sel]
        params = {k: samples.tissue[k][idx] for k in MODEL_PARAMETERS[str(model)]}
        lin = linearize_batch(str(model), params, samples.final[idx], de)
        out["x_s_m"][sel] = lin["x_s"]
        Phi, Gamma, D = discrete_plants(lin, samples.velocity_damping[idx], d.sample_time, delta=True)
        C = np.zeros(Phi.shape[1])
        C[0] = 1.0
        if d.scheduled:  # the controller frozen at each sample's set-point: one compensator per loop
            M, K, La = frozen_compensators(d, samples.final[idx])
        else:
            M, K, La = ref.M, ref.K, ref.La
        loops = Loops(M=M, K=K, La=La, Phi=Phi, Gamma=Gamma, C=C, ts=d.sample_time, gain=samples.gain[idx],
                      delay=samples.delay_samples[idx], D=D, M_minus_I=None if d.scheduled else ref.M_minus_I,
                      eigvals=eigvals)
        if not margins:
            radius = loops.spectral_radius(np.ones(len(idx)))
            out["spectral_radius"][sel] = radius
            out["linear_stable"][sel] = radius < 1.0
            continue
        a = margin_arrays(loops, points=POINTS, whole_delays=False, modulus=False)  # the per-sample keys hold neither
        out["linear_stable"][sel] = a.stable
        out["spectral_radius"][sel] = a.spectral_radius
        for k, get in MARGIN_OF.items():
            out[k][sel] = get(a)
        for k, v in a.extra.items():
            out[k][sel] = v
    for k in keys:  # an infinite margin (no crossover) is reported as undefined
        out[k][~np.isfinite(out[k])] = np.nan
    return out


def true_loop_stable(d) -> bool:
    """Whether the spec's simulation loop is linearly stable: its true tissue linearized at the
    final reference, its true Kv, robot gain and delay, closed by the designed controller."""
    sim = d.spec.simulation
    tis = sim.tissue
    one = np.ones(1)
    samples = Samples(index=np.zeros(1, dtype=np.int64), tissue_model=np.array([tis.model]),
                      tissue={k: one * v for k, v in tis.params.items()},
                      damping_exponent=np.array([tis.damping_exponent]),
                      gain=one * sim.robot_gain, velocity_damping=one * sim.true_velocity_damping(d.spec.velocity_damping),
                      delay_samples=np.array([sim.delay_samples]), noise_std=one * sim.noise_std,
                      bias=one * sim.sensor_bias, final=one * sim.reference.final)
    return bool(linear_analysis(d, samples)["linear_stable"][0])


GROWTH_SHOWN = 1e6  # a linearly unstable loop is simulated until a disturbance could grow this much
DURATION_CAP_S = 600.0


def shown_duration(spec, growing: float | None) -> float:
    """The duration of a spec written to show one loop: the spec's own, or, for a linearly
    unstable loop (``growing``: its spectral radius r > 1), long enough after the step for its
    slowest growing mode to grow GROWTH_SHOWN-fold: ln(GROWTH_SHOWN) / ln(r) samples (at most
    DURATION_CAP_S)."""
    sim = spec.simulation
    if growing is None or not growing > 1.0:
        return sim.duration
    grow = math.log(GROWTH_SHOWN) / math.log(growing) * spec.sample_time
    return float(f"{min(DURATION_CAP_S, max(sim.duration, sim.reference.step_time + grow)):.6g}")


def loop_spec(spec, tissue: dict, final: float, gain: float, velocity_damping: float, delay: int, *,
              bias: float = 0.0, noise_std: float = 0.0, seed: int | None = None,
              growing: float | None = None) -> dict:
    """A plain spec (no uncertainty block) whose simulation is one true loop: ``hcsynth
    simulate`` on it runs that loop (robustness's worst sample, certify's counterexample)."""
    data = spec.as_mapping()
    data.pop("uncertainty", None)
    data["name"] = spec.name
    sim = data["simulation"]
    sim["tissue"] = dict(tissue)
    sim["reference"]["final"] = float(final)
    sim["robot_gain"] = float(gain)
    sim["velocity_damping"] = float(velocity_damping)
    sim["delay_samples"] = int(delay)
    sim["sensor_bias"] = float(bias)
    sim["noise_std"] = float(noise_std)
    if seed is not None:
        sim["seed"] = int(seed)
    sim["duration"] = shown_duration(spec, growing)
    return data

"""Drawing the uncertain parameters: each sample's values depend on (seed, sample index)
alone, so a run gives the same numbers whatever the chunking, the workers or the engine.

A uniform number for (seed, stream, index) is the SplitMix64 finalizer of a counter,
mapped to (0, 1); normals come from its inverse CDF. Streams are fixed per quantity
(:data:`STREAMS`). The sensor noise of a simulation seeded s is normal(s, noise, k) at
step k; sample i of a robustness run measures the noise of the seed
:func:`noise_seeds` (seed, i), so a plain spec with that seed reproduces it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STREAMS = {"gain": 1, "velocity_damping": 2, "delay_samples": 3, "noise_std": 4, "bias": 5, "final": 6,
           "population": 7, "noise": 8, "noise_seed": 9, "tissue": 16}  # tissue parameter j uses 16 + j
_M = np.uint64(0xFFFFFFFFFFFFFFFF)


def _mix(seed, stream: int, index) -> np.ndarray:
    """The SplitMix64 finalizer of the counter (seed, stream, index): uint64 (arrays broadcast)."""
    with np.errstate(over="ignore"):
        x = (np.asarray(seed, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
             + np.uint64(stream) * np.uint64(0xD1B54A32D192ED03) + np.asarray(index, dtype=np.uint64))
        z = x + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def uniforms(seed, stream: int, index) -> np.ndarray:
    """Uniform numbers in (0, 1), one per index (uint64 counters), reproducible by index."""
    return ((_mix(seed, stream, index) >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53


def ndtri(u: np.ndarray) -> np.ndarray:
    """The standard normal's inverse CDF (scipy, imported when noise or a normal is drawn)."""
    from scipy.special import ndtri as f

    return f(u)


def normals(seed, stream: int, index) -> np.ndarray:
    return ndtri(uniforms(seed, stream, index))


def noise_seeds(seed: int, index) -> np.ndarray:
    """The sensor-noise seed of each sample: a spec with ``simulation.seed`` set to it
    measures the same noise (``simulation.noise_std`` times :func:`sensor_noise`)."""
    return (_mix(seed, STREAMS["noise_seed"], index) >> np.uint64(1)).astype(np.int64)


def sensor_noise(seed, k: int) -> np.ndarray:
    """Standard-normal sensor noise at step ``k`` of the simulations seeded ``seed``."""
    return normals(seed, STREAMS["noise"], k)


def draw(dist, u: np.ndarray) -> np.ndarray:
    """Values of a :class:`hcsynth.spec.Dist` from uniforms ``u``."""
    if dist.kind == "fixed":
        return np.full(u.shape, dist.a)
    if dist.kind == "uniform":
        return dist.a + (dist.b - dist.a) * u
    if dist.kind == "choice":
        vals = np.asarray(dist.values, dtype=float)
        return vals[np.minimum((u * len(vals)).astype(np.int64), len(vals) - 1)]
    z = ndtri(u)
    if dist.kind == "normal":
        return dist.a + dist.b * z
    # lognormal with the quantity's own mean a and standard deviation b
    s2 = np.log1p((dist.b / dist.a) ** 2)
    return np.exp(np.log(dist.a) - 0.5 * s2 + np.sqrt(s2) * z)


@dataclass(frozen=True)
class Samples:
    """The drawn parameters of samples ``index`` (arrays of the same length)."""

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

    def __len__(self) -> int:
        return len(self.index)

    def groups(self, rows: np.ndarray | None = None):
        """(law, damping exponent, positions in ``rows``) of each distinct tissue law among the
        samples ``rows`` (default all): every batch runs one law."""
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        models, des = self.tissue_model[rows], np.asarray(self.damping_exponent)[rows]
        for model, de in sorted(set(zip(models.tolist(), des.tolist()))):
            yield model, de, np.nonzero((models == model) & (des == de))[0]


def draw_samples(unc, index, damping_exponent: str = "beta") -> Samples:
    """The parameters of samples ``index`` under ``unc`` (a :class:`hcsynth.spec.Uncertainty`);
    ``damping_exponent`` of a parametric Hunt-Crossley tissue."""
    from ..physics.laws import MODEL_PARAMETERS

    idx = np.asarray(index, dtype=np.int64)
    seed = unc.seed

    def u(name):
        return uniforms(seed, STREAMS[name], idx)

    if unc.population:
        pick = np.minimum((u("population") * len(unc.population)).astype(np.int64), len(unc.population) - 1)
        names = sorted({k for c in unc.population for k in c.params})
        models = np.array([c.model for c in unc.population])[pick]
        tissue = {k: np.array([c.params.get(k, np.nan) for c in unc.population])[pick] for k in names}
        de = np.array([c.damping_exponent for c in unc.population])[pick]  # each member its own
        depth_of = unc.population_depth or (None,) * len(unc.population)
        depth = np.array([np.nan if v is None else float(v) for v in depth_of])[pick]
    else:
        models = np.full(len(idx), unc.tissue_model)
        tissue = {k: draw(unc.tissue[k], uniforms(seed, STREAMS["tissue"] + j, idx))
                  for j, k in enumerate(MODEL_PARAMETERS[unc.tissue_model])}
        de = np.full(len(idx), damping_exponent)
        depth = np.full(len(idx), np.nan)
    return Samples(index=idx, tissue_model=models, tissue=tissue, damping_exponent=de,
                   gain=draw(unc.gain, u("gain")), velocity_damping=draw(unc.velocity_damping, u("velocity_damping")),
                   delay_samples=draw(unc.delay_samples, u("delay_samples")).astype(np.int64),
                   noise_std=draw(unc.noise_std, u("noise_std")), bias=draw(unc.bias, u("bias")),
                   final=draw(unc.final, u("final")), indentation_max=depth)

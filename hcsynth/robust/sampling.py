"""Drawing the uncertain parameters of a robustness run: each sample's values depend on
(seed, sample index) alone (the numbers of :mod:`hcsynth.rng`), so a run gives the same
numbers whatever the chunking, the workers or the engine."""

from __future__ import annotations

import numpy as np

from ..analysis.true_loop import Samples
from ..distributions import FAMILIES
from ..rng import STREAMS, uniforms
from ..physics.laws import MODEL_PARAMETERS


def draw(dist, u: np.ndarray) -> np.ndarray:
    """Values of a :class:`hcsynth.spec.Dist` from uniforms ``u``."""
    if dist.kind == "fixed":
        return np.full(u.shape, dist.a)
    if dist.kind == "choice":
        vals = np.asarray(dist.values, dtype=float)
        return vals[np.minimum((u * len(vals)).astype(np.int64), len(vals) - 1)]
    return np.asarray(FAMILIES[dist.kind].quantile(dist.a, dist.b, u), dtype=float)


def draw_samples(unc, index, damping_exponent: str = "beta") -> Samples:
    """The parameters of samples ``index`` under ``unc`` (a :class:`hcsynth.spec.Uncertainty`);
    ``damping_exponent`` of a parametric Hunt-Crossley tissue."""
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
                   final=draw(unc.final, u("final")), indentation_max=depth,
                   surface_frequency=draw(unc.surface_frequency, u("surface_frequency")),
                   surface_amplitude=draw(unc.surface_amplitude, u("surface_amplitude")))

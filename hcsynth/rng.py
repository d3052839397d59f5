"""Reproducible random numbers: each value depends on (seed, stream, index) alone, so a run
gives the same numbers whatever the chunking, the workers or the engine.

A uniform number for (seed, stream, index) is the SplitMix64 finalizer of a counter,
mapped to (0, 1); normals come from its inverse CDF. Streams are fixed per quantity
(:data:`STREAMS`). The sensor noise of a simulation seeded s is normal(s, noise, k) at
step k; sample i of a robustness run measures the noise of the seed
:func:`noise_seeds` (seed, i), so a plain spec with that seed reproduces it.
"""

from __future__ import annotations

import numpy as np

STREAMS = {"gain": 1, "velocity_damping": 2, "delay_samples": 3, "noise_std": 4, "bias": 5, "final": 6,
           "population": 7, "noise": 8, "noise_seed": 9, "surface_frequency": 10, "surface_amplitude": 11,
           "tissue": 16}  # tissue parameter j uses 16 + j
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


class SensorNoise:
    """The standard-normal sensor noise of simulations seeded ``seeds``, one per loop: called with
    step k it gives every loop's noise at that step; ``take`` keeps some of the loops."""

    def __init__(self, seeds):
        self.seeds = np.asarray(seeds)

    def __call__(self, k: int) -> np.ndarray:
        return sensor_noise(self.seeds, k)

    def take(self, idx) -> "SensorNoise":
        return SensorNoise(self.seeds[idx])

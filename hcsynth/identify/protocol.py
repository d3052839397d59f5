"""Synthetic relaxation tests: the paper's protocol on a known law (docs/method.md,
"Identification")."""

from __future__ import annotations

import numpy as np

from ..physics.equilibrium import equilibrium
from ..physics.laws import Contact, tissue_force
from .fit import reconstruct


def relaxation_protocol(contact: Contact, sample_time: float = 1e-3, depth: float = 0.015,
                        initial_force: float = 0.5):
    """Indentation of the paper's protocol (docs/method.md): from the initial-force contact,
    ramp by ``depth`` in 0.5 s, hold 20 s, ramp back to the start in 1 s (0.1 s at rest first).
    Maxwell has no static force: it starts at x = 0.
    """
    x0 = equilibrium(contact, initial_force) if contact.law.designable else 0.0
    t = np.arange(0.0, 0.1 + 0.5 + 20.0 + 1.0 + 1e-12, sample_time)
    x = np.interp(t, [0.0, 0.1, 0.6, 20.6, 21.6], [x0, x0, x0 + depth, x0 + depth, x0])
    return t, x


def synthetic_test(contact: Contact, noise_std: float = 0.0, seed: int = 0, sample_time: float = 1e-3):
    """(t, x, F) of the protocol on ``contact``; F never negative, plus Gaussian noise."""
    t, x = relaxation_protocol(contact, sample_time)
    if contact.lag:  # from rest at the first sample
        F = reconstruct(contact.model, dict(contact.params), t, x, None)
    else:
        v = np.gradient(x, t)  # the rate of each linear piece (its mean at the kinks)
        F = tissue_force(contact, x, v)
    F = np.maximum(F, 0.0)
    rng = np.random.default_rng(seed)
    if noise_std > 0:
        F = F + noise_std * rng.standard_normal(len(F))
    return t, x, F

"""The simulated robot axis against a tissue, discretized exactly (ZOH).

Inverse dynamics leaves one unit-mass axis, xdd = U - Kv xd (eq. 18). With U held over
a sample the axis is linear, and so is the force state of a lag law
(lag dF/dt + F = K x + eta xd): the state s = [x, xd] (plus F for a lag law) advances
exactly as s(k+1) = E s(k) + e U(k). This is the one transition every simulation path
uses (scalar, batch, firmware, benchmarks).
"""

from __future__ import annotations

import numpy as np

from ..numerics import zoh
from .laws import Contact


def transition(contact: Contact, velocity_damping: float, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """(E, e) of s(k+1) = E s(k) + e U(k) for the axis on ``contact``."""
    kv = velocity_damping
    lag = contact.lag
    if lag:
        k, eta = contact.linear_rhs()
        A = np.array([[0, 1, 0], [0, -kv, 0], [k / lag, eta / lag, -1 / lag]], float)
        B = np.array([[0.0], [1.0], [0.0]])
    else:
        A = np.array([[0, 1], [0, -kv]], float)
        B = np.array([[0.0], [1.0]])
    E, e, _ = zoh(A, B, sample_time)
    return E, e[:, 0]


def advance(E: np.ndarray, e: np.ndarray, state, U):
    """s(k+1) = E s(k) + e U(k), summed left to right: ((E00 s0 + E01 s1) + ...) + e0 U.

    ``state`` is a sequence of the state's components: floats for one closed loop, arrays
    for a batch. The explicit order makes every path (scalar, batch, the firmware's C loop)
    produce the same bits.
    """
    out = []
    for i in range(len(state)):
        acc = E[i, 0] * state[0]
        for j in range(1, len(state)):
            acc = acc + E[i, j] * state[j]
        out.append(acc + e[i] * U)
    return out

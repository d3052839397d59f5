"""The simulated robot axis against a tissue, discretized exactly (ZOH).

Inverse dynamics leaves one unit-mass axis, xdd = U - Kv xd (eq. 18). With U held over
a sample the axis is linear, and so is the force state of a lag law
(lag dF/dt + F = K x + eta xd): the state s = [x, xd] (plus F for a lag law) advances
exactly as s(k+1) = E s(k) + e U(k). This is the one transition every simulation path
uses (scalar, batch, firmware, benchmarks).
"""

from __future__ import annotations

import numpy as np

import functools

import casadi as ca

from ..numerics import expm_minus_identity, squarings, zoh
from .laws import LAWS, Contact


def _axis(kv, stiffness=None, damping=None, lag=None, lib=np):
    """A and B of d/dt [x, xd(, F)] = A s + B U: the axis, and a lag law's force state."""
    if lag is None:
        A = [[0, 1], [0, -kv]]
        B = [[0.0], [1.0]]
    else:
        A = [[0, 1, 0], [0, -kv, 0], [stiffness / lag, damping / lag, -1 / lag]]
        B = [[0.0], [1.0], [0.0]]
    if lib is np:
        return np.array(A, float), np.array(B)
    return ca.vertcat(*[ca.horzcat(*row) for row in A]), ca.DM(B)


def transition(contact: Contact, velocity_damping: float, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """(E, e) of s(k+1) = E s(k) + e U(k) for the axis on ``contact``."""
    if contact.lag:
        k, eta = contact.linear_rhs()
        A, B = _axis(velocity_damping, k, eta, contact.lag)
    else:
        A, B = _axis(velocity_damping)
    E, e, _ = zoh(A, B, sample_time)
    return E, e[:, 0]


@functools.lru_cache(maxsize=64)
def _transition_function(model: str, s: int) -> ca.Function:
    """(kv, ts, parameters...) -> (E, e), the ZOH of :func:`transition` with 2^-s scaling."""
    law = LAWS[model]
    kv, ts = ca.SX.sym("kv"), ca.SX.sym("ts")
    p = {k: ca.SX.sym(k) for k in law.parameters}
    if law.lag:
        A, B = _axis(kv, law.rhs(p, 1.0, 0.0), law.rhs(p, 0.0, 1.0), p[law.lag], lib=ca)
    else:
        A, B = _axis(kv, lib=ca)
    n = A.shape[0]
    M = ca.vertcat(ca.horzcat(A, B), ca.SX.zeros(1, n + 1)) * ts
    D = expm_minus_identity(M, s)
    E = ca.SX.eye(n) + D[:n, :n]
    return ca.Function("transition", [kv, ts] + [p[k] for k in law.parameters], [ca.vec(E.T), D[:n, n]])


def transitions(model: str, params: dict, velocity_damping, sample_time: float):
    """(E, e) of many tissues at once: E (batch, n, n), e (batch, n); the same numbers as
    :func:`transition` for each (lanes grouped by the series' scaling)."""
    law = LAWS[model]
    kv = np.asarray(velocity_damping, dtype=float)
    batch = kv.shape[0]
    P = [np.broadcast_to(np.asarray(params[k], dtype=float), (batch,)) if law.lag else np.zeros(batch)
         for k in law.parameters]
    n = 3 if law.lag else 2
    E, e = np.empty((batch, n, n)), np.empty((batch, n))
    # the scaling each lane's own transition would choose (infinity norm of the augmented M)
    if law.lag:
        c = Contact(model, {k: P[i] for i, k in enumerate(law.parameters)})
        k_, eta = c.rhs(1.0, 0.0), c.rhs(0.0, 1.0)
        lag = P[law.parameters.index(law.lag)]
        norm = np.maximum(np.maximum(1.0, kv + 1.0), (np.abs(k_) + np.abs(eta) + 1.0) / lag) * sample_time
    else:
        norm = np.maximum(1.0, kv + 1.0) * sample_time
    svals = np.array([squarings(float(v)) for v in norm])
    for s in np.unique(svals):
        sel = np.nonzero(svals == s)[0]
        f = _transition_function(model, int(s)).map(len(sel))
        Ef, ef = f(kv[sel][None, :], sample_time, *[p[sel][None, :] for p in P])
        E[sel] = np.array(Ef).T.reshape(len(sel), n, n)
        e[sel] = np.array(ef).T
    return E, e


def advance(E: np.ndarray, e: np.ndarray, state, U):
    """s(k+1) = E s(k) + e U(k), summed left to right: ((E00 s0 + E01 s1) + ...) + e0 U.

    ``state`` is a sequence of the state's components: floats for one closed loop, arrays
    for a batch. ``E`` (n, n) and ``e`` (n,) are shared, or per loop (batch, n, n) and
    (batch, n). The explicit order makes every path (scalar, batch, the firmware's C loop)
    produce the same bits.
    """
    per_lane = np.ndim(E) == 3
    out = []
    for i in range(len(state)):
        row = E[:, i] if per_lane else E[i]
        acc = row[..., 0] * state[0]
        for j in range(1, len(state)):
            acc = acc + row[..., j] * state[j]
        out.append(acc + (e[:, i] if per_lane else e[i]) * U)
    return out

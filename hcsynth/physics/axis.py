"""The simulated robot axis against a tissue, discretized exactly (ZOH).

Inverse dynamics leaves one unit-mass axis, xdd = U - Kv xd (eq. 18). With U held over
a sample the axis is linear, and so is the force state of a lag law
(lag dF/dt + F = K x + eta xd): the state s = [x, xd] (plus F for a lag law) advances
exactly as s(k+1) = E s(k) + e U(k). This is the one transition every simulation path
uses (scalar, batch, firmware, benchmarks).

A lag law linear in a nonlinear strain g(x) (qlv: g = x^beta) drives its force state with
g instead: the state F decays by exp(-Ts/lag) in E, and :class:`StrainInput` adds the
strain's contribution, exact when g is linear in time over the sample (a first-order
hold on g between g(x(k)) and g(x(k+1)); docs/method.md, "Contact laws").
"""

from __future__ import annotations

import numpy as np

from dataclasses import dataclass

from ..numerics import zoh, zoh_batch
from .laws import LAWS, Contact


def _axis(kv, stiffness=None, damping=None, lag=None):
    """A and B of d/dt [x, xd(, F)] = A s + B U: the axis, and a lag law's force state."""
    if lag is None:
        return np.array([[0, 1], [0, -kv]], float), np.array([[0.0], [1.0]])
    return (np.array([[0, 1, 0], [0, -kv, 0], [stiffness / lag, damping / lag, -1 / lag]], float),
            np.array([[0.0], [1.0], [0.0]]))


def velocity_model(velocity_damping: float, sample_time: float) -> tuple[float, float]:
    """(a - 1, b) of the axis's velocity over one sample with U held, v(k+1) = v + ((a - 1) v + b U)
    (xdd = U - Kv xd discretized by the one ZOH; a - 1 to its own relative precision): the model
    the controller's life cycle carries to know the velocity it drives at."""
    _, b, da = zoh(np.array([[-float(velocity_damping)]]), np.array([[1.0]]), sample_time)
    return float(da[0, 0]), float(b[0, 0])


def transition(contact: Contact, velocity_damping: float, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """(E, e) of s(k+1) = E s(k) + e U(k) for the axis on ``contact``."""
    if contact.lag:
        k, eta = contact.strain_rhs() if contact.law.strain is None else (0.0, 0.0)
        A, B = _axis(velocity_damping, k, eta, contact.lag)
    else:
        A, B = _axis(velocity_damping)
    E, e, _ = zoh(A, B, sample_time)
    return E, e[:, 0]


def transitions(model: str, params: dict, velocity_damping, sample_time: float):
    """(E, e) of many tissues at once: E (batch, n, n), e (batch, n); the same numbers as
    :func:`transition` for each."""
    law = LAWS[model]
    kv = np.asarray(velocity_damping, dtype=float)
    batch = kv.shape[0]
    if law.lag:
        c = Contact(model, {k: np.broadcast_to(np.asarray(params[k], dtype=float), (batch,)) for k in law.parameters})
        z, one = np.zeros(batch), np.ones(batch)
        k_, eta = c.strain_rhs() if law.strain is None else (z, z)
        lag = c.params[law.lag]
        A = np.stack([np.stack([z, one, z], -1), np.stack([z, -kv, z], -1),
                      np.stack([k_ / lag, eta / lag, -one / lag], -1)], 1)
        B = np.broadcast_to(np.array([[0.0], [1.0], [0.0]]), (batch, 3, 1))
    else:
        z, one = np.zeros(batch), np.ones(batch)
        A = np.stack([np.stack([z, one], -1), np.stack([z, -kv], -1)], 1)
        B = np.broadcast_to(np.array([[0.0], [1.0]]), (batch, 2, 1))
    E, e, _ = zoh_batch(A, B, sample_time)
    return E, e[:, :, 0]


@dataclass(frozen=True)
class StrainInput:
    """The strain's share of a strain law's force state over one sample:
    F(k+1) = exp(-Ts/lag) F(k) + a0 g(x(k)) + a1 g(x(k+1)), exact for g linear in time
    over the sample. With phi = lag (1 - exp(-Ts/lag)) / Ts:
    a1 = K (1 - phi) + (eta/lag) phi, a0 = K (phi - exp(-Ts/lag)) - (eta/lag) phi
    (a0 + a1 = K (1 - exp(-Ts/lag)): at rest F = K g)."""

    contact: Contact
    a0: object
    a1: object

    def __call__(self, x_old, x_new):
        return self.a0 * self.contact.strain(x_old) + self.a1 * self.contact.strain(x_new)


def strain_input(contact: Contact, sample_time: float) -> StrainInput | None:
    """The :class:`StrainInput` of a strain law (None for the others); array parameters give
    per-loop coefficients."""
    if contact.law.strain is None:
        return None
    return StrainInput(contact, *_hold_coefficients(contact, sample_time))


def _hold_coefficients(contact: Contact, sample_time: float) -> tuple:
    """(a0, a1) of a lag law over one sample with its strain linear in time over the sample:
    F(k+1) = exp(-Ts/lag) F(k) + a0 g(k) + a1 g(k+1) (see :class:`StrainInput`)."""
    K, eta = contact.strain_rhs()
    lag = np.asarray(contact.params[contact.law.lag], dtype=float)
    d = np.exp(-sample_time / lag)
    phi = lag * -np.expm1(-sample_time / lag) / sample_time
    inst = eta / lag
    return K * (phi - d) - inst * phi, K * (1.0 - phi) + inst * phi


@dataclass(frozen=True)
class SurfaceInput:
    """A moving surface's share of an algebraic-strain lag law's force state (Kelvin-Boltzmann:
    gamma dF/dt + F = K (x - x_surf) + eta (xd - x_surf')) over one sample, as the strain input
    takes it (first-order hold of x_surf over the sample): F(k+1) -= a0 x_surf(k) + a1 x_surf(k+1)."""

    a0: object
    a1: object


def surface_input(contact: Contact, sample_time: float) -> SurfaceInput | None:
    """The :class:`SurfaceInput` of a lag law whose force state follows x in the axis's matrix
    (Kelvin-Boltzmann); None for the algebraic laws (their force is the law's at the indentation)
    and the strain laws (their strain input takes the indentation itself)."""
    if not contact.law.lag or contact.law.strain is not None:
        return None
    return SurfaceInput(*_hold_coefficients(contact, sample_time))


def advance(E: np.ndarray, e: np.ndarray, state, U, strain: StrainInput | None = None, surface=None):
    """s(k+1) = E s(k) + e U(k), summed left to right: ((E00 s0 + E01 s1) + ...) + e0 U.

    ``state`` is a sequence of the state's components: floats for one closed loop, arrays
    for a batch. ``E`` (n, n) and ``e`` (n,) are shared, or per loop (batch, n, n) and
    (batch, n). The explicit order makes every path (scalar, batch, the firmware's C loop)
    produce the same bits. ``strain`` adds a strain law's input to the force state.
    ``surface`` = (x_surf(k), x_surf(k+1), :class:`SurfaceInput` or None) of a moving surface
    under a lag law: the strain is taken at the indentation, or the surface's share subtracted.
    """
    per_lane = np.ndim(E) == 3
    out = []
    for i in range(len(state)):
        row = E[:, i] if per_lane else E[i]
        acc = row[..., 0] * state[0]
        for j in range(1, len(state)):
            acc = acc + row[..., j] * state[j]
        out.append(acc + (e[:, i] if per_lane else e[i]) * U)
    if strain is not None:
        if surface is None:
            out[2] = out[2] + strain(state[0], out[0])
        else:
            out[2] = out[2] + strain(state[0] - surface[0], out[0] - surface[1])
    elif surface is not None and surface[2] is not None:
        out[2] = out[2] - (surface[2].a0 * surface[0] + surface[2].a1 * surface[1])
    return out

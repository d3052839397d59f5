"""The plant from the auxiliary input U to the contact force F, and its ZOH discretization.

docs/method.md, "Plant and ZOH". One unit-mass axis with velocity damping Kv (eq. 18) against the
linearized contact:

- algebraic laws: G(s) = (lambda_tilde s + K_tilde) / (s^2 + Kv s)            (eq. 23)
- Kelvin-Boltzmann: G(s) = (eta s + K) / ((gamma s + 1)(s^2 + Kv s))

realized in observable canonical form (eq. 24), so the first state is F.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..numerics import frozen, zoh, zoh_batch
from ..physics.linearize import Linearization


@dataclass(frozen=True)
class Plant:
    """Continuous plant x' = A x + B U, F = C x (observable canonical form)."""

    A: np.ndarray
    B: np.ndarray  # n x 1
    C: np.ndarray  # 1 x n
    num: tuple[float, ...]  # G(s) numerator, highest power first
    den: tuple[float, ...]  # G(s) denominator, monic, highest power first

    @property
    def order(self) -> int:
        return self.A.shape[0]


@dataclass(frozen=True)
class DiscretePlant:
    """x(k) = Phi x(k-1) + Gamma u(k-1), y(k) = C x(k)   (eq. 25-26)."""

    Phi: np.ndarray
    Gamma: np.ndarray  # n x 1
    C: np.ndarray
    sample_time: float
    Phi_minus_I: np.ndarray  # Phi - I, accurate where Phi is close to I (the step's delta form)


def _canonical(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A (N, n, n), B (N, n), b, a of the observable canonical form of num/den (rows: systems)."""
    N, n = den.shape[0], den.shape[1] - 1
    a = den[:, 1:] / den[:, :1]
    b = np.zeros((N, n))
    b[:, n - num.shape[1]:] = num / den[:, :1]
    A = np.zeros((N, n, n))
    A[:, :, 0] = -a
    A[:, np.arange(n - 1), np.arange(1, n)] = 1.0
    return A, b, b, a


def observable_canonical(num: list[float], den: list[float]) -> Plant:
    """Observable canonical realization of num(s)/den(s), den monic of degree n.

    With den = s^n + a1 s^(n-1) + ... + an and num = b1 s^(n-1) + ... + bn:
    A has -a in its first column and ones on the superdiagonal, B = b, C = e1'.
    """
    A, B, b, a = _canonical(np.asarray([num], dtype=float), np.asarray([den], dtype=float))
    n = A.shape[1]
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return Plant(A=frozen(A[0]), B=frozen(B[0].reshape(n, 1)), C=frozen(C),
                 num=tuple(float(v) for v in b[0]), den=(1.0,) + tuple(float(v) for v in a[0]))


def _polynomials(K_tilde, lambda_tilde, lag, kv) -> tuple[np.ndarray, np.ndarray]:
    """num (N, 2) and den (N, 3 or 4) of G(s) (eq. 23; (gamma s + 1)(s^2 + Kv s) with a lag)."""
    num = np.stack([lambda_tilde, K_tilde], -1)
    one, zero = np.ones_like(kv), np.zeros_like(kv)
    if np.any(lag):  # the product (lag s + 1)(s^2 + Kv s), term by term as np.polymul forms it
        den = np.stack([lag * one, lag * kv + one, lag * zero + kv, zero], -1)
    else:
        den = np.stack([one, kv, zero], -1)
    return num, den


def continuous_plant(lin: Linearization, velocity_damping: float) -> Plant:
    """G(s) from U to F for the linearized contact (eq. 22-24)."""
    num, den = _polynomials(np.array([lin.K_tilde]), np.array([lin.lambda_tilde]), np.array([lin.lag]),
                            np.array([float(velocity_damping)]))
    return observable_canonical(list(num[0]), list(den[0]))


def discrete_plants(lin: dict, velocity_damping, sample_time: float, delta: bool = False) -> tuple:
    """Phi (N, n, n) and Gamma (N, n) of many linearized tissues (``lin`` from
    :func:`hcsynth.physics.linearize.linearize_batch`, all with or all without a lag) on
    axes of damping ``velocity_damping``; the same numbers as one by one. With ``delta``,
    Phi - I (accurate) as a third array."""
    kv = np.broadcast_to(np.asarray(velocity_damping, dtype=float), lin["K_tilde"].shape)
    num, den = _polynomials(lin["K_tilde"], lin["lambda_tilde"], lin["lag"], kv)
    A, B, _, _ = _canonical(num, den)
    Phi, Gamma, D = zoh_batch(A, B[:, :, None], sample_time)
    return (Phi, Gamma[:, :, 0], D) if delta else (Phi, Gamma[:, :, 0])


def discretize(plant: Plant, sample_time: float) -> DiscretePlant:
    """Zero-order-hold discretization of ``plant`` at ``sample_time`` (eq. 25-26)."""
    Phi, Gamma, D = zoh(plant.A, plant.B, sample_time)
    return DiscretePlant(Phi=frozen(Phi), Gamma=frozen(Gamma), C=plant.C, sample_time=sample_time,
                         Phi_minus_I=frozen(D))

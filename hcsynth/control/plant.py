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

from ..numerics import frozen, zoh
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


def observable_canonical(num: list[float], den: list[float]) -> Plant:
    """Observable canonical realization of num(s)/den(s), den monic of degree n.

    With den = s^n + a1 s^(n-1) + ... + an and num = b1 s^(n-1) + ... + bn:
    A has -a in its first column and ones on the superdiagonal, B = b, C = e1'.
    """
    n = len(den) - 1
    a = np.asarray(den[1:], dtype=float) / den[0]
    b = np.zeros(n)
    b[n - len(num):] = np.asarray(num, dtype=float) / den[0]
    A = np.zeros((n, n))
    A[:, 0] = -a
    A[np.arange(n - 1), np.arange(1, n)] = 1.0
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return Plant(A=frozen(A), B=frozen(b.reshape(n, 1)), C=frozen(C),
                 num=tuple(float(v) for v in b), den=(1.0,) + tuple(float(v) for v in a))


def continuous_plant(lin: Linearization, velocity_damping: float) -> Plant:
    """G(s) from U to F for the linearized contact (eq. 22-24)."""
    kv = velocity_damping
    num = [lin.lambda_tilde, lin.K_tilde]
    den = [1.0, kv, 0.0]  # s^2 + Kv s
    if lin.lag:
        den = list(np.polymul([lin.lag, 1.0], den))  # (gamma s + 1)(s^2 + Kv s)
    return observable_canonical(num, den)


def discretize(plant: Plant, sample_time: float) -> DiscretePlant:
    """Zero-order-hold discretization of ``plant`` at ``sample_time`` (eq. 25-26)."""
    Phi, Gamma, D = zoh(plant.A, plant.B, sample_time)
    return DiscretePlant(Phi=frozen(Phi), Gamma=frozen(Gamma), C=plant.C, sample_time=sample_time,
                         Phi_minus_I=frozen(D))

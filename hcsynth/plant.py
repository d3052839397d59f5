"""The plant from the auxiliary input U to the contact force F, and its ZOH discretization.

method.md sec. 3. One unit-mass axis with velocity damping Kv (eq. 18) against the
linearized contact:

- algebraic laws: G(s) = (lambda_tilde s + K_tilde) / (s^2 + Kv s)            (eq. 23)
- Kelvin-Boltzmann: G(s) = (eta s + K) / ((gamma s + 1)(s^2 + Kv s))

realized in observable canonical form (eq. 24), so the first state is F.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .contact import Linearization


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


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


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
    return Plant(A=_frozen(A), B=_frozen(b.reshape(n, 1)), C=_frozen(C),
                 num=tuple(float(v) for v in b), den=(1.0,) + tuple(float(v) for v in a))


def continuous_plant(lin: Linearization, velocity_damping: float) -> Plant:
    """G(s) from U to F for the linearized contact (eq. 22-24)."""
    kv = velocity_damping
    num = [lin.lambda_tilde, lin.K_tilde]
    den = [1.0, kv, 0.0]  # s^2 + Kv s
    if lin.lag:
        den = list(np.polymul([lin.lag, 1.0], den))  # (gamma s + 1)(s^2 + Kv s)
    return observable_canonical(num, den)


def expm_minus_identity(M) -> ca.DM:
    """expm(M) - I, accurate even where expm(M) is close to I (fast sampling).

    Matrix exponential in CasADi by scaling and squaring of the Taylor series
    (eq. 26): ``casadi.expm`` needs a plugin the PyPI wheel lacks. M is scaled by 2^-s
    so that its infinity norm is at most 1/2; D = sum_{k>=1} X^k / k! is summed to
    order 20 (truncation below 1e-25 relative) and squared s times as
    (I + D)^2 - I = 2 D + D^2, never forming I + D, so entries like
    exp(-Kv Ts) - 1 keep their relative accuracy.
    """
    M = ca.DM(M)
    n = M.shape[0]
    norm = float(ca.norm_inf(M))
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0 else 0
    X = M / 2.0**s
    D = ca.DM.zeros(n, n)
    term = ca.DM.eye(n)
    for k in range(1, 21):
        term = ca.mtimes(term, X) / k
        D = D + term
    for _ in range(s):
        D = 2 * D + ca.mtimes(D, D)
    return D


def expm(M) -> ca.DM:
    """Matrix exponential (see :func:`expm_minus_identity`)."""
    return ca.DM.eye(ca.DM(M).shape[0]) + expm_minus_identity(M)


def zoh_augmented(A, B, sample_time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH discretization: expm([[A, B], [0, 0]] Ts) = [[Phi, Gamma], [0, I]].

    Returns Phi, Gamma and Phi - I (the latter accurate to its own relative precision).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    D = np.array(expm_minus_identity(M * sample_time))
    return np.eye(n) + D[:n, :n], D[:n, n:], D[:n, :n]


def discretize(plant: Plant, sample_time: float) -> DiscretePlant:
    """Zero-order-hold discretization of ``plant`` at ``sample_time`` (eq. 25-26)."""
    Phi, Gamma, D = zoh_augmented(plant.A, plant.B, sample_time)
    return DiscretePlant(Phi=_frozen(Phi), Gamma=_frozen(Gamma), C=plant.C, sample_time=sample_time,
                         Phi_minus_I=_frozen(D))

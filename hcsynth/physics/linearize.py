"""Linearization of a contact law at the desired force (docs/method.md, "Linearization").

The equilibrium comes from :mod:`hcsynth.physics.equilibrium`; the linear coefficients
are CasADi Jacobians of the law at (x_s, 0). The paper's closed forms (eq. 9-11) serve
only as test oracles.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .equilibrium import equilibria
from .laws import LAWS, Contact


@dataclass(frozen=True)
class Linearization:
    """First-order model ``F ~ K_tilde x + lambda_tilde xd + offset`` at (x_s, 0), eq. 11."""

    x_s: float  # equilibrium indentation [m], eq. 9
    K_tilde: float  # dF/dx at (x_s, 0) [N/m]
    lambda_tilde: float  # dF/dxd at (x_s, 0) [N s/m]
    offset: float  # F_d - K_tilde x_s [N]; (1 - beta) F_d for HC
    lag: float  # the time constant of dF/dt [s] (gamma for Kelvin-Boltzmann), else 0


@functools.lru_cache(maxsize=32)
def _jacobian(model: str, damping_exponent: str, batch: int) -> ca.Function:
    law = LAWS[model]
    x, xd = ca.SX.sym("x"), ca.SX.sym("xd")
    P = ca.SX.sym("p", len(law.parameters))
    f = law.rhs({k: P[i] for i, k in enumerate(law.parameters)}, x, xd, damping_exponent)
    fn = ca.Function("linear_coefficients", [x, xd, P], [ca.jacobian(f, x), ca.jacobian(f, xd)])
    return fn.map(batch) if batch > 1 else fn


def linearize_batch(model: str, params: dict, force, damping_exponent: str = "beta") -> dict:
    """The linearization of many tissues (parameter and force arrays broadcast): arrays
    ``x_s``, ``K_tilde``, ``lambda_tilde``, ``offset``, ``lag``."""
    law = LAWS[model]
    cols = np.broadcast_arrays(*[np.asarray(params[k], dtype=float) for k in law.parameters],
                               np.asarray(force, dtype=float))
    P, F = np.vstack([c.ravel() for c in cols[:-1]]), cols[-1].ravel()
    x_s = equilibria(model, {k: P[i] for i, k in enumerate(law.parameters)}, F, damping_exponent).ravel()
    k_t, l_t = (np.array(v).ravel() for v in _jacobian(model, damping_exponent, len(F))(x_s[None, :], 0.0, P))
    lag = P[law.parameters.index(law.lag)] if law.lag else np.zeros(len(F))
    return {"x_s": x_s, "K_tilde": k_t, "lambda_tilde": l_t, "offset": F - k_t * x_s, "lag": lag}


def linearize(contact: Contact, force: float) -> Linearization:
    """Linearize ``contact`` at the equilibrium for ``force`` (eq. 7-11).

    Raises EquilibriumError when there is none (Maxwell; no convergence).
    """
    x_s = float(equilibria(contact.model, dict(contact.params), force, contact.damping_exponent))
    # the Jacobian of the law with its parameters as constants (the batch passes them as symbols:
    # the same derivative, evaluated with CasADi's constant folding here)
    x, xd = ca.SX.sym("x"), ca.SX.sym("xd")
    f = contact.rhs(x, xd)
    jac = ca.Function("linear_coefficients", [x, xd], [ca.jacobian(f, x), ca.jacobian(f, xd)])
    k_t, l_t = (float(v) for v in jac(x_s, 0.0))
    return Linearization(x_s=x_s, K_tilde=k_t, lambda_tilde=l_t, offset=force - k_t * x_s, lag=contact.lag)

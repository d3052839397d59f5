"""Linearization of a contact law at the desired force (docs/method.md, "Linearization").

The equilibrium comes from :mod:`hcsynth.physics.equilibrium`; the linear coefficients
are CasADi Jacobians of the law at (x_s, 0). The paper's closed forms (eq. 9-11) serve
only as test oracles.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .equilibrium import equilibrium
from .laws import Contact


@dataclass(frozen=True)
class Linearization:
    """First-order model ``F ~ K_tilde x + lambda_tilde xd + offset`` at (x_s, 0), eq. 11."""

    x_s: float  # equilibrium indentation [m], eq. 9
    K_tilde: float  # dF/dx at (x_s, 0) [N/m]
    lambda_tilde: float  # dF/dxd at (x_s, 0) [N s/m]
    offset: float  # F_d - K_tilde x_s [N]; (1 - beta) F_d for HC
    lag: float  # the time constant of dF/dt [s] (gamma for Kelvin-Boltzmann), else 0


def linearize(contact: Contact, force: float) -> Linearization:
    """Linearize ``contact`` at the equilibrium for ``force`` (eq. 7-11).

    Raises EquilibriumError when there is none (Maxwell; no convergence).
    """
    x_s = equilibrium(contact, force)
    x, xd = ca.SX.sym("x"), ca.SX.sym("xd")
    f = contact.rhs(x, xd)
    jac = ca.Function("linear_coefficients", [x, xd], [ca.jacobian(f, x), ca.jacobian(f, xd)])
    k_t, l_t = (float(v) for v in jac(x_s, 0.0))
    return Linearization(x_s=x_s, K_tilde=k_t, lambda_tilde=l_t, offset=force - k_t * x_s, lag=contact.lag)

"""Contact laws in CasADi and their linearization at the desired force.

method.md sec. 1-2. Each law is written once, symbolically; the equilibrium is found
by a CasADi rootfinder and the linear coefficients are CasADi Jacobians. The closed
forms of the paper (eq. 9-11) serve only as test oracles.

Every law is split as  ``lag * dF/dt + F = static(x) + damping(x, xd)``; the
algebraic laws have ``lag = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .errors import DesignError
from .spec import MAXWELL_REASON, Contact


@dataclass(frozen=True)
class Law:
    """A contact law as CasADi functions.

    ``rhs(x, xd)`` is the right-hand side ``static + damping`` and ``lag`` the time
    constant multiplying dF/dt (0 for the algebraic laws, gamma for
    Kelvin-Boltzmann, alpha for Maxwell).
    """

    contact: Contact
    rhs: ca.Function
    lag: float

    @property
    def algebraic(self) -> bool:
        return self.lag == 0.0


def _hc_damping_power(p, damping_exponent: str):
    return p["beta"] if damping_exponent == "beta" else p["beta"] - 1.0


#: The right-hand sides static + damping of the laws, F(x, xd) for the algebraic ones
#: (method.md sec. 1). Written with +, * and ** only, so the same function builds the
#: CasADi expression and evaluates a numpy batch (hcsynth.batch).
RHS = {
    "elastic": lambda p, x, xd, de="beta": p["K"] * x,
    "kelvin_voigt": lambda p, x, xd, de="beta": p["K"] * x + p["b"] * xd,
    # eq. 5; eq. 40's F-double-dot is dF/dt
    "kelvin_boltzmann": lambda p, x, xd, de="beta": p["K"] * x + p["eta"] * xd,
    "maxwell": lambda p, x, xd, de="beta": p["b"] * xd,
    # x^beta damping (Table 1, eq. 39); eq. 6's x^(beta-1) only on request
    "hunt_crossley": lambda p, x, xd, de="beta": p["K"] * x ** p["beta"]
    + p["lambda"] * x ** _hc_damping_power(p, de) * xd,
}
LAG = {"kelvin_boltzmann": "gamma", "maxwell": "alpha"}  # the time constant of dF/dt


def law(contact: Contact) -> Law:
    """Build the CasADi law of ``contact`` (method.md sec. 1, Table 1)."""
    x = ca.SX.sym("x")
    xd = ca.SX.sym("xd")
    m = contact.model
    f = RHS[m](contact.params, x, xd, contact.damping_exponent)
    lag = float(contact.params[LAG[m]]) if m in LAG else 0.0
    return Law(contact=contact, rhs=ca.Function(f"{m}_rhs", [x, xd], [f], ["x", "xd"], ["F"]), lag=lag)


@dataclass(frozen=True)
class Linearization:
    """First-order model ``F ~ K_tilde x + lambda_tilde xd + offset`` at (x_s, 0), eq. 11."""

    force: float  # F_d [N]
    x_s: float  # equilibrium indentation [m], eq. 9
    K_tilde: float  # dF/dx at (x_s, 0) [N/m]
    lambda_tilde: float  # dF/dxd at (x_s, 0) [N s/m]
    offset: float  # F_d - K_tilde x_s [N]; (1 - beta) F_d for HC
    lag: float  # gamma for Kelvin-Boltzmann, else 0


def equilibrium(lw: Law, force: float, field: str = "operating_point.force", source: str = "<spec>") -> float:
    """Indentation x_s > 0 with static force ``force``: solves rhs(x_s, 0) = force.

    Newton's method from x = force / K: for the laws here rhs(x, 0) is increasing
    and convex or concave in x, so the iterates stay positive and ``x^beta`` is
    never evaluated at x < 0.
    """
    if lw.contact.model == "maxwell":
        raise DesignError(source, field.replace("operating_point.force", "contact.model"), MAXWELL_REASON)
    # dimensionless: x = x0 * xi with x0 = force / K, residual relative to the force
    xi = ca.SX.sym("xi")
    fd = ca.SX.sym("fd")
    x0 = force / lw.contact.params["K"]
    g = lw.rhs(x0 * xi, 0) / fd - 1.0
    solver = ca.rootfinder("equilibrium", "newton", {"x": xi, "p": fd, "g": g},
                           {"abstol": 1e-15, "abstolStep": 1e-16, "max_iter": 200, "error_on_fail": False})
    x_s = x0 * float(solver(1.0, force))
    residual = force * float(ca.Function("residual", [xi, fd], [g])(x_s / x0, force))
    if not (x_s > 0 and abs(residual) <= 1e-9 * max(1.0, force)):
        raise DesignError(source, field, f"no equilibrium indentation found for {force!r} N "
                                         f"(residual {residual:.3g} N)")
    return x_s


def linearize(contact: Contact, force: float, source: str = "<spec>") -> Linearization:
    """Linearize the law at the equilibrium for ``force`` (method.md sec. 2, eq. 7-11)."""
    lw = law(contact)
    x_s = equilibrium(lw, force, source=source)
    x = ca.SX.sym("x")
    xd = ca.SX.sym("xd")
    f = lw.rhs(x, xd)
    jac = ca.Function("linear_coefficients", [x, xd], [ca.jacobian(f, x), ca.jacobian(f, xd)])
    k_t, l_t = (float(v) for v in jac(x_s, 0.0))
    return Linearization(force=force, x_s=x_s, K_tilde=k_t, lambda_tilde=l_t,
                         offset=force - k_t * x_s, lag=lw.lag)

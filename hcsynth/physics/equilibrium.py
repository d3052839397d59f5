"""The static equilibrium: the indentation at which a law pushes with a given force.

One CasADi rootfinder per law, with the law's parameters and the force as its
parameters, serves a single tissue and a batch of them (``Function.map``): the design's
linearization point, the simulation's initial rest and the batch of many tissues all
come from this one definition.
"""

from __future__ import annotations

import functools
import hashlib

import casadi as ca
import numpy as np

from .laws import LAWS, Contact


class EquilibriumError(ValueError):
    """No equilibrium (the caller names the field it came from)."""


@functools.lru_cache(maxsize=32)
def _solver(model: str, damping_exponent: str, batch: int):
    law = LAWS[model]
    xi = ca.SX.sym("xi")
    P = ca.SX.sym("p", len(law.parameters) + 1)
    p = {k: P[i] for i, k in enumerate(law.parameters)}
    force = P[len(law.parameters)]
    # dimensionless: x = x0 xi with x0 = force / K (the law's stiffness), residual relative to the force
    g = law.rhs(p, force / p[law.stiffness] * xi, 0.0, damping_exponent) / force - 1.0
    solver = ca.rootfinder("equilibrium", "fast_newton", {"x": xi, "p": P, "g": g},
                           {"abstol": 1e-15, "abstolStep": 1e-16, "max_iter": 200, "error_on_fail": False,
                            "show_eval_warnings": False})
    residual = ca.Function("residual", [xi, P], [g])
    if batch > 1:
        solver, residual = solver.map(batch), residual.map(batch)
    return solver, residual


_SOLVED: dict = {}  # the last batches solved: (model, exponent, parameters) -> (xi, residual)
SOLVED_MAX = 8


def _solve(model: str, damping_exponent: str, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The dimensionless roots and residuals of the batch P (parameters and force in rows). A
    robustness chunk asks for the same batch more than once (its validity, the closed loops'
    rest, the linearization): the last few batches are kept, keyed by their exact bytes."""
    key = (model, damping_exponent, P.shape, hashlib.sha256(P.tobytes()).digest())
    if key not in _SOLVED:
        batch = P.shape[1]
        solver, residual = _solver(model, damping_exponent, batch)
        xi = np.array(solver(np.ones((1, batch)), P)).ravel()
        res = np.array(residual(xi, P)).ravel()
        if len(_SOLVED) >= SOLVED_MAX:
            _SOLVED.pop(next(iter(_SOLVED)))
        _SOLVED[key] = (xi, res)
    xi, res = _SOLVED[key]
    return xi.copy(), res.copy()


def equilibria(model: str, params: dict, force, damping_exponent: str = "beta", strict: bool = True) -> np.ndarray:
    """x_s > 0 of every tissue with ``rhs(x_s, 0) = force`` (parameter arrays broadcast).

    Newton's method from x = force / K: for the laws here rhs(x, 0) is increasing and
    convex or concave in x, so the iterates stay positive. Raises EquilibriumError when a
    tissue has none (Maxwell, or no convergence); with ``strict`` False such a tissue's x_s is
    NaN instead (a batch of drawn tissues, some out of any law's range).
    """
    law = LAWS[model]
    if not law.designable:
        raise EquilibriumError(law.refusal)
    cols = np.broadcast_arrays(*[np.asarray(params[k], dtype=float) for k in law.parameters],
                               np.asarray(force, dtype=float))
    shape = cols[0].shape
    P = np.vstack([c.ravel() for c in cols])
    xi, res = _solve(model, damping_exponent, P)
    with np.errstate(all="ignore"):  # an overflow here is a tissue without equilibrium, reported below
        x_s = xi * P[-1] / P[law.parameters.index(law.stiffness)]
    with np.errstate(all="ignore"):
        bad = ~((x_s > 0) & np.isfinite(x_s) & (np.abs(res) * P[-1] <= 1e-9 * np.maximum(1.0, P[-1])))
    if bad.any() and not strict:
        return np.where(bad, np.nan, x_s).reshape(shape)
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise EquilibriumError(f"no equilibrium indentation found for {float(P[-1, i])!r} N "
                               f"(residual {float(res[i] * P[-1, i]):.3g} N)")
    return x_s.reshape(shape)


def equilibrium(contact: Contact, force: float) -> float:
    """The equilibrium indentation x_s [m] of one tissue at ``force`` [N]."""
    return float(equilibria(contact.model, dict(contact.params), force, contact.damping_exponent))
